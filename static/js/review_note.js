// The last review of a sample on the annotation page: decision, reason, comment, reviewer
// and time, next to the instances it concerns, so an annotator sees why a sample came
// back without leaving the page. Data: GET /api/samples/{stem}/reviews (newest first).

import { shortTime } from "./text.js";
import { formatDateTime } from "./format.js";

/** What to do about a rejection, by its reason (app/services/reviews.py REJECT_REASONS). */
export const REJECT_ADVICE = {
  "points not on the glass frame": "Move the points onto the glass frame (the wall or sill around the pane), then submit for review again.",
  "wrong instance": "Put the points on the frame of the pane they belong to, then submit for review again.",
  "instance missing": "Annotate the pane that has no points yet, then submit for review again.",
  "plane does not fit": "Fix the points the plane does not fit (the red ones), then submit for review again.",
  "mask is wrong": "Fix the glass mask (Polygon, Brush, Eraser), then submit for review again.",
};
const OTHER_ADVICE = "Fix what the comment says, then submit for review again.";

/** The advice for a rejection with `reason` (any other reason: follow the comment). */
export function adviceFor(reason) {
  return REJECT_ADVICE[reason] || OTHER_ADVICE;
}

/**
 * Fill `box` with the newest of `reviews` (or hide it when there is none). version: the
 * annotation's current version, to say when it was saved again since the review. me:
 * the signed-in user's name ("you"). status: the sample's workflow status now; once the
 * sample was submitted again (labeled) or accepted since a rejection, the rejection is
 * history ("Rejected earlier", data-decision="earlier"), not a red box beside the badge.
 */
export function renderReviewNote(box, reviews, { version = null, me = null, status = null } = {}) {
  const r = reviews && reviews.length ? reviews[0] : null;
  box.replaceChildren();
  box.hidden = !r;
  if (!r) return null;
  const rejected = r.decision === "reject";
  const earlier = rejected && (status === "labeled" || status === "accepted")
    && (version === null || version > r.version);
  box.dataset.decision = earlier ? "earlier" : r.decision;
  const who = r.reviewer && r.reviewer === me ? "you" : (r.reviewer || "a reviewer");
  const head = document.createElement("p");
  head.className = "review-head";
  const badge = document.createElement("span");
  badge.className = earlier ? "badge review-earlier" : `badge status-${rejected ? "rejected" : "accepted"}`;
  badge.textContent = earlier ? "Rejected earlier" : rejected ? "Rejected" : "Accepted";
  const by = document.createElement("span");
  by.className = "review-by";
  by.textContent = ` by ${who} · ${shortTime(r.created_at)} · version ${r.version}`;
  by.title = formatDateTime(r.created_at);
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
  if (earlier) {
    const since = document.createElement("p");
    since.className = "review-since muted";
    since.textContent = status === "accepted" ? `Accepted since (version ${version ?? "?"}).`
      : `Reworked and submitted again (version ${version ?? "?"}): waiting for review.`;
    box.append(since);
    return r;
  }
  if (version !== null && version > r.version) {
    const since = document.createElement("p");
    since.className = "review-since muted";
    since.textContent = `Saved again since (version ${version}).`;
    box.append(since);
  }
  if (rejected) {
    const todo = document.createElement("p");
    todo.className = "review-since review-advice";
    todo.textContent = adviceFor(r.reason);
    box.append(todo);
  }
  return r;
}
