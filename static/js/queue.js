// The sample queue: status filters with counts, dataset progress, next-unlabeled /
// next-to-review, and the paged list of samples.

import {
  api, formatTime, initHeader, meta, pageUrl, ROLE_CAN, showError, STATUS_LABELS, statusBadge,
} from "./api.js";

const $ = (id) => document.getElementById(id);
const PAGE = 50;
const ORDER = ["unlabeled", "in_progress", "labeled", "rejected", "accepted"];

const params = new URLSearchParams(location.search);
const state = {
  status: params.get("status") || "",
  offset: Math.max(0, parseInt(params.get("offset") || "0", 10) || 0),
  q: params.get("q") || "",
  user: null,
  counts: {},
  total: 0,
};

function syncUrl() {
  const p = new URLSearchParams();
  if (state.status) p.set("status", state.status);
  if (state.offset) p.set("offset", String(state.offset));
  if (state.q) p.set("q", state.q);
  history.replaceState(null, "", "/queue" + (p.toString() ? `?${p}` : ""));
}

function renderProgress(counts) {
  const total = Object.values(counts).reduce((a, b) => a + b, 0);
  const bar = $("progress-bar");
  bar.replaceChildren();
  for (const s of ["accepted", "labeled", "in_progress", "rejected"]) {
    const n = counts[s] || 0;
    if (!n || !total) continue;
    const seg = document.createElement("span");
    seg.className = `seg-${s}`;
    seg.style.width = `${(100 * n) / total}%`;
    seg.title = `${STATUS_LABELS[s]}: ${n}`;
    bar.append(seg);
  }
  const accepted = counts.accepted || 0;
  const done = accepted + (counts.labeled || 0);
  const pct = (x) => (total ? Math.round((100 * x) / total) : 0);
  $("progress-text").textContent = total
    ? `${accepted} of ${total} accepted (${pct(accepted)}%) · ${done} labeled or accepted (${pct(done)}%) · `
      + `${counts.unlabeled || 0} unlabeled`
    : "The dataset has no samples.";
  bar.setAttribute("aria-label", `Dataset progress: ${$("progress-text").textContent}`);
}

function renderFilters(counts) {
  const box = $("filters");
  box.replaceChildren();
  const total = Object.values(counts).reduce((a, b) => a + b, 0);
  const make = (status, label, n) => {
    const b = document.createElement("button");
    b.type = "button";
    b.dataset.status = status;
    b.setAttribute("aria-pressed", String(state.status === status));
    b.title = status ? `Show only ${label.toLowerCase()} samples` : "Show every sample";
    b.innerHTML = `${label} <span class="count" data-count="${n}">${n}</span>`;
    b.addEventListener("click", () => { state.status = status; state.offset = 0; load(); });
    box.append(b);
  };
  make("", "All", total);
  for (const s of ORDER) make(s, STATUS_LABELS[s], counts[s] || 0);
  const search = document.createElement("label");
  search.className = "search";
  search.title = "Show samples whose name contains this text";
  search.innerHTML = 'Find <input type="search" id="search" placeholder="sample name">';
  box.append(search);
  const input = search.querySelector("input");
  input.value = state.q;
  let timer = 0;
  input.addEventListener("input", () => {
    clearTimeout(timer);
    timer = setTimeout(() => { state.q = input.value.trim(); state.offset = 0; load({ keepFocus: true }); }, 300);
  });
}

function actionLinks(sample) {
  const cell = document.createElement("td");
  const wrap = document.createElement("div");
  wrap.className = "actions-cell";
  const role = state.user.role;
  const a = document.createElement("a");
  a.className = "button-link";
  a.href = pageUrl("annotate", sample.stem, { status: state.status });
  a.textContent = ROLE_CAN.annotate(role) && sample.status !== "accepted" ? "Annotate" : "View";
  a.title = `Open ${sample.stem} on the annotation page`;
  wrap.append(a);
  if (sample.status !== "unlabeled" && ROLE_CAN.review(role)) { // only those who can review
    const r = document.createElement("a");
    r.className = "button-link";
    r.href = pageUrl("review", sample.stem, { status: state.status });
    r.textContent = "Review";
    r.title = `Open ${sample.stem} on the review page`;
    wrap.append(r);
  }
  cell.append(wrap);
  return cell;
}

function renderRows(items) {
  const body = $("rows");
  body.replaceChildren();
  if (!items.length) {
    const tr = document.createElement("tr");
    tr.innerHTML = `<td colspan="7" class="empty">No samples${state.status ? " with this status" : ""}.</td>`;
    body.append(tr);
    return;
  }
  for (const s of items) {
    const tr = document.createElement("tr");
    tr.dataset.stem = s.stem;
    const stem = document.createElement("td");
    stem.className = "stem";
    const link = document.createElement("a");
    link.href = pageUrl("annotate", s.stem, { status: state.status });
    link.textContent = s.stem;
    stem.append(link);
    const status = document.createElement("td");
    status.append(statusBadge(s.status));
    const inst = document.createElement("td");
    inst.className = "num";
    inst.textContent = s.instance_count === 0 ? "no glass marked" : s.instance_count ?? "—";
    if (s.instance_count === 0) inst.title = "No glass mask yet: draw the panes on the annotate page";
    const ver = document.createElement("td");
    ver.className = "num";
    ver.textContent = String(s.version);
    const changed = document.createElement("td");
    changed.textContent = s.updated_at ? `${formatTime(s.updated_at)}${s.updated_by ? " · " + s.updated_by : ""}` : "—";
    const review = document.createElement("td");
    const r = s.last_review;
    review.textContent = r ? `${r.decision === "accept" ? "accepted" : "rejected"}${r.reviewer ? " by " + r.reviewer : ""}`
      + `${r.reason ? ": " + r.reason : ""}` : "—";
    if (r && r.comment) review.title = r.comment;
    tr.append(stem, status, inst, ver, changed, review, actionLinks(s));
    body.append(tr);
  }
}

async function load({ keepFocus = false } = {}) {
  syncUrl();
  const p = new URLSearchParams({ offset: String(state.offset), limit: String(PAGE) });
  if (state.status) p.set("status", state.status);
  if (state.q) p.set("q", state.q);
  try {
    const page = await api(`/api/samples?${p}`);
    state.counts = page.counts;
    state.total = page.total;
    renderProgress(page.counts);
    if (!keepFocus) renderFilters(page.counts);
    else {
      for (const b of $("filters").querySelectorAll("button")) {
        b.setAttribute("aria-pressed", String(state.status === b.dataset.status));
      }
    }
    renderRows(page.items);
    const last = Math.min(page.offset + page.items.length, page.total);
    $("page-info").textContent = page.total ? `${page.offset + 1}–${last} of ${page.total}` : "";
    $("page-prev").disabled = page.offset <= 0;
    $("page-next").disabled = last >= page.total;
    updateNextButtons(page.counts);
    document.body.dataset.ready = "true";
  } catch (err) { showError(err); }
}

function updateNextButtons(counts) {
  $("next-unlabeled").disabled = !counts.unlabeled;
  $("next-rework").disabled = !counts.rejected;
  $("next-review").disabled = !counts.labeled;
}

async function openFirst(status, page) {
  try {
    const list = await api(`/api/samples?status=${status}&limit=1`);
    if (!list.items.length) { load(); return; }
    location.assign(pageUrl(page, list.items[0].stem, { status }));
  } catch (err) { showError(err); }
}

async function main() {
  const [user, info] = await Promise.all([initHeader(), meta()]);
  state.user = user;
  $("dataset-name").textContent = `· ${info.dataset}`;
  document.title = `GlassRecon · ${info.dataset}`;
  for (const b of document.querySelectorAll("[data-needs]")) {
    b.hidden = !ROLE_CAN[b.dataset.needs](user.role);
  }
  $("next-unlabeled").addEventListener("click", () => openFirst("unlabeled", "annotate"));
  $("next-rework").addEventListener("click", () => openFirst("rejected", "annotate"));
  $("next-review").addEventListener("click", () => openFirst("labeled", "review"));
  $("page-prev").addEventListener("click", () => { state.offset = Math.max(0, state.offset - PAGE); load(); });
  $("page-next").addEventListener("click", () => { state.offset += PAGE; load(); });
  await load();
}

main().catch(showError);
