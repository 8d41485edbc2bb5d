// The annotate page's history panel: the sample's saves grouped into editing sessions
// (GET /api/samples/{stem}/sessions), so a sample at version 15 before its first submit
// reads "3 editing sessions, 15 autosaves" instead of fifteen versions.

import { api, sampleUrl } from "./api.js";
import { formatRange } from "./format.js";
import { plural } from "./text.js";

/** "3 editing sessions, 15 autosaves, submitted once" (or "no saves yet"). */
export function sessionsSummary(data) {
  if (!data || !data.saves) return "no saves yet";
  const submits = data.submits === 0 ? "not submitted yet"
    : data.submits === 1 ? "submitted once" : `submitted ${data.submits} times`;
  return `${plural(data.sessions.length, "editing session")}, ${plural(data.saves, "autosave")}, ${submits}`;
}

/** One line per session: who, when, how many saves, versions, whether it ended in a submit. */
export function sessionLine(x) {
  const versions = x.from_version === x.to_version ? `v${x.to_version}` : `v${x.from_version} → v${x.to_version}`;
  return `${x.user || "someone"} · ${formatRange(x.started_at, x.ended_at)} · ${plural(x.saves, "save")} (${versions})`
    + (x.submitted ? " · submitted" : "");
}

/** Fill the <details> panel `el` (its <summary> and list) from `data`. */
export function renderEditSessions(el, data) {
  const summary = el.querySelector("summary");
  summary.textContent = `History: ${sessionsSummary(data)}`;
  summary.title = `Every save (autosaves too) is a version; saves of one person less than `
    + `${Math.round((data?.gap_s ?? 1200) / 60)} minutes apart are one editing session (a submit or a review ends one)`;
  const list = el.querySelector("ol");
  list.replaceChildren();
  for (const x of data?.sessions || []) {
    const li = document.createElement("li");
    li.textContent = sessionLine(x);
    if (x.submitted) li.className = "submitted";
    list.append(li);
  }
  el.hidden = false;
}

/** Load and show the sessions of `stem` in `el` (a failure leaves the panel hidden). */
export async function loadEditSessions(stem, el) {
  try {
    renderEditSessions(el, await api(sampleUrl(stem, "/sessions")));
  } catch (err) {
    el.hidden = true;
    console.warn("history unavailable:", err.message);
  }
}
