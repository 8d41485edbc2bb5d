// Small wording helpers shared by the pages: plurals and times as a person reads them.

/** "1 sample", "2 samples" (word: the singular; plural: when it is not word + "s"). */
export function plural(n, word, pluralWord = `${word}s`) {
  return `${n} ${n === 1 ? word : pluralWord}`;
}

/** "10:42" today, "3 May, 10:42" another day, from an ISO time (or "—"). */
export function shortTime(iso, now = new Date()) {
  if (!iso) return "—";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return String(iso);
  const clock = d.toLocaleTimeString(undefined, { hour: "2-digit", minute: "2-digit" });
  if (d.toDateString() === now.toDateString()) return clock;
  const day = d.toLocaleDateString(undefined, { day: "numeric", month: "short",
                                               year: d.getFullYear() === now.getFullYear() ? undefined : "numeric" });
  return `${day}, ${clock}`;
}
