// Fetch wrapper for the GlassRecon REST API (the login cookie goes along by itself),
// error display, and the shared page header (js/topbar.js).

import { renderTopbar, ROLE_CAN } from "./topbar.js";
import { formatDateTime } from "./format.js";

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

/** Whether a request of this page has been answered as signed in: before that a 401 means
 * the page was opened without a session (e.g. from the browser's cache) and there is
 * nothing to keep, so it goes to the login page and back. */
let hadSession = false;

/**
 * Call the API. `body` (an object) is sent as JSON. Resolves to the parsed JSON (or the
 * Response itself with `raw: true`); rejects with ApiError carrying the server's
 * `detail`. A 401 (the session is gone: the cookie expired or was removed) never leaves
 * the page: a dialog on it asks to sign in again (signInAgain) and the same request is then
 * sent once more, so an unsaved edit is kept and saved; `noRedirect` turns that off (the
 * 401 is the caller's). A page that never had a session goes to `/login?next=` instead.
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
  for (let attempt = 0; ; attempt++) {
    try {
      resp = await fetch(path, init);
    } catch (err) {
      if (err.name === "AbortError") throw err;
      throw new ApiError(0, "the server cannot be reached (" + err.message + ")", {});
    }
    if (resp.status !== 401 || noRedirect) break;
    if (!hadSession) {
      location.assign(loginUrl());
      throw new ApiError(401, "not signed in", { redirecting: true });
    }
    if (attempt > 0 || !(await signInAgain())) {
      throw new ApiError(401, "you are signed out (the session ended): sign in to go on; "
        + "nothing is lost on this page", {});
    }
  }
  if (resp.status !== 401) hadSession = true;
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

// ------------------------------------------------------------------ signing in again

let signingIn = null;

/** The token in what was pasted: a token, or a sign-in link with `?token=`. */
export function tokenOf(text) {
  const t = (text || "").trim();
  try {
    const fromLink = new URL(t, location.origin).searchParams.get("token");
    if (fromLink) return fromLink;
  } catch { /* not a link */ }
  return t;
}

/**
 * The session is gone: ask for the token in a dialog on this page (whatever is being
 * edited stays). Resolves true once signed in (POST /api/login set a new cookie), false
 * when the user chose "Not now". Several requests failing at once share one dialog.
 */
export function signInAgain() {
  if (!signingIn) signingIn = askToSignIn().finally(() => { signingIn = null; });
  return signingIn;
}

function signInDialog() {
  let dlg = document.getElementById("signin-dialog");
  if (dlg) return dlg;
  dlg = document.createElement("dialog");
  dlg.id = "signin-dialog";
  dlg.className = "dialog signin-dialog";
  dlg.setAttribute("aria-labelledby", "signin-title");
  dlg.innerHTML = `
    <h2 id="signin-title">Sign in again to go on</h2>
    <p id="signin-text">Your session has ended (it expired, or you signed out in another tab).
      Nothing on this page is lost: sign in and what you were doing is saved and carries on.</p>
    <form id="signin-form" method="dialog">
      <label for="signin-token">Token or sign-in link</label>
      <input id="signin-token" type="password" autocomplete="current-password" required
             spellcheck="false" placeholder="glr_… or the link you signed in with">
      <p id="signin-error" class="signin-error" role="alert" hidden></p>
      <div class="row">
        <button type="button" id="signin-later" title="Keep the page as it is; the next save asks again">Not now</button>
        <button type="submit" id="signin-submit" class="primary">Sign in</button>
      </div>
    </form>`;
  document.body.append(dlg);
  return dlg;
}

function askToSignIn() {
  const dlg = signInDialog();
  const form = dlg.querySelector("#signin-form");
  const input = dlg.querySelector("#signin-token");
  const error = dlg.querySelector("#signin-error");
  const submit = dlg.querySelector("#signin-submit");
  error.hidden = true;
  input.value = "";
  return new Promise((resolve) => {
    const done = (ok) => {
      form.removeEventListener("submit", onSubmit);
      dlg.querySelector("#signin-later").removeEventListener("click", onLater);
      dlg.removeEventListener("cancel", onCancel);
      if (dlg.open) dlg.close();
      resolve(ok);
    };
    const onLater = () => done(false);
    const onCancel = (ev) => { ev.preventDefault(); done(false); };
    const onSubmit = async (ev) => {
      ev.preventDefault();
      const token = tokenOf(input.value);
      if (!token) return;
      submit.disabled = true;
      try {
        const resp = await fetch("/api/login", {
          method: "POST", credentials: "same-origin",
          headers: { Accept: "application/json", "Content-Type": "application/json" },
          body: JSON.stringify({ token }),
        });
        if (resp.ok) {
          mePromise = null; // the user may have changed
          done(true);
          return;
        }
        let detail = "";
        try { detail = (await resp.json()).detail || ""; } catch { /* not JSON */ }
        error.textContent = resp.status === 401 || resp.status === 422
          ? `That token was not accepted (${detail || "unknown or disabled token"}): check it and try again.`
          : `Signing in failed: ${detail || "HTTP " + resp.status}.`;
      } catch (err) {
        error.textContent = `The server cannot be reached (${err.message}): try again in a moment.`;
      } finally {
        submit.disabled = false;
      }
      error.hidden = false;
      input.select();
    };
    form.addEventListener("submit", onSubmit);
    dlg.querySelector("#signin-later").addEventListener("click", onLater);
    dlg.addEventListener("cancel", onCancel);
    if (!dlg.open) dlg.showModal();
    input.focus();
  });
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
  const region = toastRegion();
  for (const old of region.querySelectorAll(".toast")) { // the same message again: one of it
    if (old.firstChild?.textContent === message) old.remove();
  }
  region.append(el);
  if (ms > 0) setTimeout(() => el.remove(), ms);
  return el;
}

export function showError(err) {
  if (err && err.name === "AbortError") return;
  if (err instanceof ApiError && err.status === 401 && err.body.redirecting) return; // to /login
  if (err instanceof ApiError && err.status === 401) { // signed out, "Not now": no bug
    const shown = [...toastRegion().querySelectorAll(".toast")].some((t) => t.firstChild?.textContent === err.message);
    if (!shown) toast(err.message, "info"); // several requests failed at once: say it once
    return;
  }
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
/** GET /api/meta (statuses, reject reasons, depth kinds...), cached for the page (and
 * shared with request.js, which reads the methods from it: globalThis.glassreconMeta). */
export function meta() {
  if (!metaPromise) {
    const shared = globalThis.glassreconMeta || Promise.resolve(null);
    metaPromise = shared.then((m) => m ?? api("/api/meta"));
  }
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

/** A date and time as every page writes it (js/format.js: "Dec 24, 2026, 9:45 AM"). */
export const formatTime = formatDateTime;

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
