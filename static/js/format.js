// One way to write a date and time on every page: "Dec 24, 2026, 9:45 AM" (issue 26).

const DATE_TIME = new Intl.DateTimeFormat("en-US", {
  month: "short", day: "numeric", year: "numeric", hour: "numeric", minute: "2-digit",
});

/** "Dec 24, 2026, 9:45 AM" (local time) from an ISO time, a Date or epoch ms; "—" when
 * missing; the input itself when it is no date. */
export function formatDateTime(value) {
  if (value === null || value === undefined || value === "") return "—";
  const d = value instanceof Date ? value : new Date(value);
  if (Number.isNaN(d.getTime())) return String(value);
  return DATE_TIME.format(d);
}

/** "9:45 AM – 10:12 AM" on one day, else both in full. */
export function formatRange(start, end) {
  const a = new Date(start), b = new Date(end);
  if (Number.isNaN(a.getTime()) || Number.isNaN(b.getTime())) return `${formatDateTime(start)} – ${formatDateTime(end)}`;
  if (a.toDateString() !== b.toDateString()) return `${formatDateTime(a)} – ${formatDateTime(b)}`;
  const clock = new Intl.DateTimeFormat("en-US", { hour: "numeric", minute: "2-digit" });
  return `${formatDateTime(a)} – ${clock.format(b)}`;
}
