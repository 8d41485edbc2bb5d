// Small wording helpers shared by the pages: plurals and times as a person reads them.

import { formatDateTime } from "./format.js";

/** "1 sample", "2 samples" (word: the singular; plural: when it is not word + "s"). */
export function plural(n, word, pluralWord = `${word}s`) {
  return `${n} ${n === 1 ? word : pluralWord}`;
}

/** "9:45 AM" today, else "Dec 24, 2026, 9:45 AM" (js/format.js: one format on every
 * page), from an ISO time (or "—"). */
export function shortTime(iso, now = new Date()) {
  if (!iso) return "—";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return String(iso);
  if (d.toDateString() !== now.toDateString()) return formatDateTime(d);
  return d.toLocaleTimeString("en-US", { hour: "numeric", minute: "2-digit" });
}
