// The last review of a sample on the annotation page: decision, reason, comment, reviewer
// and time, next to the instances it concerns, so an annotator sees why a sample came
// back without leaving the page. Data: GET /api/samples/{stem}/reviews (newest first).

import { shortTime } from "./text.js";

/**
 * Fill `box` with the newest of `reviews` (or hide it when there is none). version: the
 * annotation's current version, to say when it was saved again since the review. me:
 * the signed-in user's name ("you").
 */
export function renderReviewNote(box, reviews, { version = null, me = null } = {}) {
  const r = reviews && reviews.length ? reviews[0] : null;
  box.replaceChildren();
  box.hidden = !r;
  if (!r) return null;
  const rejected = r.decision === "reject";
  box.dataset.decision = r.decision;
  const who = r.reviewer && r.reviewer === me ? "you" : (r.reviewer || "a reviewer");
  const head = document.createElement("p");
  head.className = "review-head";
  const badge = document.createElement("span");
  badge.className = `badge status-${rejected ? "rejected" : "accepted"}`;
  badge.textContent = rejected ? "Rejected" : "Accepted";
  const by = document.createElement("span");
  by.className = "review-by";
  by.textContent = ` by ${who} · ${shortTime(r.created_at)} · version ${r.version}`;
  by.title = new Date(r.created_at).toLocaleString();
  head.append(badge, by);
  box.append(head);
  if (r.reason) {
    const reason = document.createElement("p");
    reason.className = "review-reason";
    reason.textContent = `Reason: ${r.reason}`;
    box.append(reason);
  }
  if (r.comment) {
    const c = document.createElement("blockquote");
    c.className = "review-comment";
    c.textContent = r.comment;
    box.append(c);
  }
  if (version !== null && version > r.version) {
    const since = document.createElement("p");
    since.className = "review-since muted";
    since.textContent = `Saved again since (version ${version}).`;
    box.append(since);
  } else if (rejected) {
    const todo = document.createElement("p");
    todo.className = "review-since muted";
    todo.textContent = "Fix the points, then submit for review again.";
    box.append(todo);
  }
  return r;
}
