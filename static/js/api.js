// Fetch wrapper for the GlassRecon REST API (the login cookie goes along by itself),
// error display, and the shared page header (js/topbar.js).

import { renderTopbar, ROLE_CAN } from "./topbar.js";

export class ApiError extends Error {
  constructor(status, detail, body) {
    super(detail);
    this.status = status;
    this.detail = detail;
    this.body = body || {};
  }
}

function loginUrl() {
  const here = location.pathname + location.search;
  return "/login?next=" + encodeURIComponent(here);
}

/**
 * Call the API. `body` (an object) is sent as JSON. Resolves to the parsed JSON (or the
 * Response itself with `raw: true`); rejects with ApiError carrying the server's
 * `detail`. A 401 sends the browser to the login page unless `noRedirect`.
 */
export async function api(path, { method = "GET", body, raw = false, noRedirect = false,
                                  signal } = {}) {
  const init = { method, credentials: "same-origin", headers: { Accept: "application/json" },
                 signal };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let resp;
  try {
    resp = await fetch(path, init);
  } catch (err) {
    if (err.name === "AbortError") throw err;
    throw new ApiError(0, "the server cannot be reached (" + err.message + ")", {});
  }
  if (resp.status === 401 && !noRedirect) {
    location.assign(loginUrl());
    throw new ApiError(401, "not signed in", {});
  }
  if (!resp.ok) {
    let data = {};
    try { data = await resp.json(); } catch { /* not JSON */ }
    const detail = typeof data.detail === "string" ? data.detail
      : `${method} ${path} failed: HTTP ${resp.status}`;
    throw new ApiError(resp.status, detail, data);
  }
  if (raw) return resp;
  if (resp.status === 204) return null;
  return resp.json();
}

export function sampleUrl(stem, rest = "") {
  return `/api/samples/${encodeURIComponent(stem)}${rest}`;
}

// ------------------------------------------------------------------ messages

function toastRegion() {
  let region = document.getElementById("toasts");
  if (!region) {
    region = document.createElement("div");
    region.id = "toasts";
    region.className = "toasts";
    region.setAttribute("role", "alert");
    region.setAttribute("aria-live", "assertive");
    document.body.append(region);
  }
  return region;
}

/** Show a message for a while (kind: "error" | "info" | "ok"). */
export function toast(message, kind = "error", ms = 6000) {
  const el = document.createElement("div");
  el.className = `toast toast-${kind}`;
  el.textContent = message;
  const close = document.createElement("button");
  close.type = "button";
  close.className = "toast-close";
  close.textContent = "×";
  close.title = "Dismiss";
  close.setAttribute("aria-label", "Dismiss message");
  close.addEventListener("click", () => el.remove());
  el.append(close);
  toastRegion().append(el);
  if (ms > 0) setTimeout(() => el.remove(), ms);
  return el;
}

export function showError(err) {
  if (err && err.name === "AbortError") return;
  if (err instanceof ApiError && err.status === 401) return; // redirecting
  toast(err instanceof Error ? err.message : String(err), "error");
  console.error(err);
}

// ------------------------------------------------------------------ header

let mePromise = null;
/** The signed-in user {id, name, role, active} (cached for the page). */
export function me() {
  if (!mePromise) mePromise = api("/api/me");
  return mePromise;
}

let metaPromise = null;
/** GET /api/meta (statuses, reject reasons, depth kinds...), cached for the page. */
export function meta() {
  if (!metaPromise) metaPromise = api("/api/meta");
  return metaPromise;
}

export { ROLE_CAN };

/** The shared top bar (js/topbar.js: pages, user, role, sign out) for the signed-in user. */
export async function initHeader() {
  const user = await me();
  renderTopbar(user, { logout: () => api("/api/logout", { method: "POST", noRedirect: true }) });
  return user;
}

/** Query parameter or the last path segment after `/prefix/`. */
export function stemFromLocation(prefix) {
  const q = new URLSearchParams(location.search).get("stem");
  if (q) return q;
  const parts = location.pathname.split("/").filter(Boolean);
  if (parts.length >= 2 && parts[0] === prefix) return decodeURIComponent(parts.slice(1).join("/"));
  return null;
}

export function pageUrl(page, stem, extra = {}) {
  const params = new URLSearchParams({ stem, ...extra });
  for (const [k, v] of [...params]) if (v === "" || v == null) params.delete(k);
  return `/${page}?${params}`;
}

export function formatTime(iso) {
  if (!iso) return "—";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  return d.toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" });
}

export const STATUS_LABELS = {
  unlabeled: "Unlabeled",
  in_progress: "In progress",
  labeled: "Labeled",
  accepted: "Accepted",
  rejected: "Rejected",
};

export function statusBadge(status) {
  const el = document.createElement("span");
  el.className = `badge status-${status}`;
  el.textContent = STATUS_LABELS[status] || status;
  return el;
}

/** Whether keyboard shortcuts should ignore this event (typing in a field). */
export function isTyping(event) {
  const t = event.target;
  if (!(t instanceof HTMLElement)) return false;
  const tag = t.tagName;
  return tag === "INPUT" || tag === "TEXTAREA" || tag === "SELECT" || t.isContentEditable;
}

/**
 * The sample after / before `stem` in stem order (optionally among one status). Pages
 * through GET /api/samples. Returns the neighbour's stem or null.
 */
export async function neighbour(stem, direction, { status } = {}) {
  const limit = 1000;
  let offset = 0;
  let prevLast = null;
  for (let guard = 0; guard < 1000; guard++) {
    const params = new URLSearchParams({ offset, limit });
    if (status) params.set("status", status);
    const page = await api(`/api/samples?${params}`);
    const stems = page.items.map((s) => s.stem);
    if (!stems.length) return null;
    // stems are in sorted order; the current one need not be in this status any more
    if (direction > 0) {
      const next = stems.find((s) => s > stem);
      if (next) return next;
    } else {
      const before = stems.filter((s) => s < stem);
      if (before.length < stems.length) return before.length ? before[before.length - 1] : prevLast;
      prevLast = stems[stems.length - 1];
    }
    offset += stems.length;
    if (offset >= page.total) return direction > 0 ? null : prevLast;
  }
  return null;
}
