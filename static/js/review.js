// The review page: RGB with the annotation and the depth (GT by default) side by side,
// per-instance plane diagnostics flagged against thresholds, accept / reject.

import {
  api, ApiError, formatTime, initHeader, isTyping, meta, neighbour, pageUrl, ROLE_CAN, sampleUrl,
  showError, statusBadge, stemFromLocation, toast,
} from "./api.js";
import { CanvasView } from "./canvas_view.js";
import { cssColor, overlayLayers } from "./colors.js";
import { drawColorbar, rangeFromHeaders } from "./colorbar.js";
import { loadMaskIds, loadSensorDepth } from "./depth.js";
import { fitFeedback, pointClass, RESIDUAL_COLORS, worstPoint } from "./fit_feedback.js";
import { carriedParams, viewerUrlFromPage } from "./request.js";
import { shortTime } from "./text.js";

/** Flag thresholds when the server gives none (GET /api/meta `review_thresholds`). */
export const DEFAULT_THRESHOLDS = { rms_mm: 10, border_jump_mm: 30, hull_ratio_min: 0.5 };
/** The fixed depth colour range (meters) for comparing samples; the default is per sample. */
export const FIXED_RANGE_M = [0, 10];
const FIXED_KEY = "glassrecon.review.fixedRange";
/** After a decision, go on to the next sample waiting for review (remembered; on by default). */
const AUTO_NEXT_KEY = "glassrecon.review.autoNext";
/** How long the page shows the decision before it opens the next sample (ms). */
export const AUTO_NEXT_MS = 2500;
/** A message the next page shows (the decision made on the page left behind). */
const CARRY_KEY = "glassrecon.review.carried";

const $ = (id) => document.getElementById(id);

const state = {
  stem: null, detail: null, annotation: null, user: null, meta: null,
  thresholds: { ...DEFAULT_THRESHOLDS },
  rgb: null, depthImages: new Map(), depthKind: "gt", layers: null, depth: null,
  opacity: 0.3, cursor: null,
  statusFilter: new URLSearchParams(location.search).get("status") || "",
  fixedRange: localStorage.getItem(FIXED_KEY) === "true",
  reviews: [],
  autoNext: localStorage.getItem(AUTO_NEXT_KEY) !== "false",
};

let reasonHint = null; // the "choose a reason" toast, gone once it is answered
let autoTimer = null;

function dropReasonHint() {
  reasonHint?.remove();
  reasonHint = null;
}

let rgbView = null, depthView = null;

async function loadBitmap(url) {
  const resp = await api(url, { raw: true });
  return { bitmap: await createImageBitmap(await resp.blob()), range: rangeFromHeaders(resp) };
}

function drawPoints(ctx, view) {
  for (const inst of state.annotation?.instances || []) {
    const id = inst.mask_id;
    const worst = worstIndex(inst);
    inst.points.forEach((p, i) => {
      const s = view.toScreen(p[0], p[1]);
      if (i === worst) {
        ctx.beginPath();
        ctx.arc(s.x, s.y, 10, 0, 2 * Math.PI);
        ctx.strokeStyle = RESIDUAL_COLORS[pointClass(inst, i)];
        ctx.lineWidth = 2.5;
        ctx.stroke();
      }
      ctx.beginPath();
      ctx.arc(s.x, s.y, 5, 0, 2 * Math.PI);
      ctx.fillStyle = id ? cssColor(id) : "#ffffff";
      ctx.fill();
      ctx.lineWidth = 1.5;
      ctx.strokeStyle = "rgba(0,0,0,0.85)";
      ctx.stroke();
    });
  }
}

function drawCursor(ctx, view) {
  if (!state.cursor) return;
  const s = view.toScreen(state.cursor.u, state.cursor.v);
  view.cursor = { x: s.x, y: s.y };
  view.drawCrosshair(ctx);
}

function makeDelegate(kind) {
  return {
    drawImage(ctx) {
      if (kind === "rgb") {
        if (state.rgb) ctx.drawImage(state.rgb.bitmap, 0, 0);
        if (state.layers && state.opacity > 0) {
          ctx.globalAlpha = state.opacity;
          ctx.drawImage(state.layers.fill, 0, 0);
          ctx.globalAlpha = 1;
        }
      } else {
        const img = state.depthImages.get(state.depthShown);
        if (img) ctx.drawImage(img.bitmap, 0, 0);
      }
    },
    draw(ctx, view) {
      drawCursor(ctx, view); // under the points
      drawPoints(ctx, view);
    },
    hover(u, v) {
      state.cursor = u === null ? null : { u, v };
      $("cursor-pos").textContent = u === null ? "u —, v —" : `u ${u}, v ${v}`;
      $("cursor-depth").textContent = u === null || !state.depth ? "sensor depth —"
        : `sensor depth ${state.depth.describe(u, v)}`;
      rgbView.invalidate();
      depthView.invalidate();
    },
    viewChanged(v) { $("zoom-level").textContent = `${Math.round(v.scale * 100)}%`; },
  };
}

function worstIndex(inst) { return worstPoint(inst); }

const DEPTH_LABELS = { gt: "GT depth", raw: "Raw sensor depth", completed: "Completed depth" };

/** The depth image URL of `kind`: the sample's own range (the server's default: 1st-99th
 * percentile of the valid sensor depth, shared by raw, GT and completed), or the fixed range. */
function depthUrl(kind, fixed) {
  const base = sampleUrl(state.stem, `/depth/${encodeURIComponent(kind)}.png`);
  return fixed && !kind.startsWith("prior-") ? `${base}?min=${FIXED_RANGE_M[0]}&max=${FIXED_RANGE_M[1]}` : base;
}

async function showDepth(kind) {
  state.depthKind = kind;
  $("depth-kind").value = kind;
  const isPrior = kind.startsWith("prior-");
  const fixed = state.fixedRange && !isPrior;
  $("fixed-range").disabled = isPrior;
  const key = `${kind}|${fixed ? "fixed" : "sample"}`;
  let img = state.depthImages.get(key);
  const missing = $("depth-missing");
  if (!img) {
    try {
      img = await loadBitmap(depthUrl(kind, fixed));
      state.depthImages.set(key, img);
      missing.hidden = true;
    } catch (err) {
      if (err instanceof ApiError && err.status === 404) {
        missing.textContent = err.detail;
        missing.hidden = false;
        $("colorbar-box").hidden = true;
        depthView.invalidate();
        return;
      }
      throw err;
    }
  } else {
    missing.hidden = true;
  }
  if (state.depthKind !== kind) return; // switched meanwhile
  state.depthShown = key;
  $("colorbar-box").hidden = !img.range;
  if (img.range) {
    const r = img.range;
    const name = DEPTH_LABELS[kind] || `Prior ${kind.slice(6)}`;
    const unit = r.unit === "m" ? "m" : r.unit;
    const how = isPrior ? "its own range" : fixed ? `fixed ${FIXED_RANGE_M[0]}–${FIXED_RANGE_M[1]} m`
      : `this sample: ${r.lo.toFixed(2)}–${r.hi.toFixed(2)} m`;
    const label = $("colorbar-unit");
    label.textContent = `${name}, ${unit} · ${how}`;
    label.dataset.scale = isPrior ? "prior" : fixed ? "fixed" : "sample";
    label.title = isPrior ? "the prior in its own units (relative depth or disparity)"
      : fixed ? "one fixed range for every sample, to compare samples"
        : "scaled to this sample: 1st–99th percentile of its valid sensor depth (raw, GT and "
          + "completed share it, as on the annotation page)";
    await drawColorbar($("colorbar"), r, { invert: r.unit === "disparity" });
  }
  depthView.invalidate();
}

function fmt(x, digits = 1) { return x === null || x === undefined ? "—" : x.toFixed(digits); }

function renderFacts() {
  const d = state.detail, a = state.annotation;
  const facts = [
    ["Status", null],
    ["Version", String(a.version)],
    ["Saved", a.updated_at ? `${formatTime(a.updated_at)}${a.updated_by ? " by " + a.updated_by : ""}` : "never"],
    ["Size", `${d.width} × ${d.height} px`],
    ["Instances", `${d.instances.length} in the mask, ${a.instances.filter((i) => i.points.length).length} annotated`],
  ];
  const dl = $("facts");
  dl.replaceChildren();
  for (const [k, v] of facts) {
    const dt = document.createElement("dt");
    dt.textContent = k;
    const dd = document.createElement("dd");
    if (v === null) dd.append(statusBadge(a.status)); else dd.textContent = v;
    dl.append(dt, dd);
  }
  $("sample-status").replaceChildren(statusBadge(a.status));
}

/** Where a saved instance's points came from (older saves: manual). */
const SOURCE_TITLES = {
  suggested: "a machine suggestion accepted unchanged",
  edited: "a machine suggestion the annotator then changed",
  manual: "clicked by hand",
};
function sourceOf(inst) { return SOURCE_TITLES[inst.source] ? inst.source : "manual"; }

/** Per-instance diagnostics; returns the number of flagged instances. */
function renderDiagnostics() {
  const t = state.thresholds;
  $("th-rms").textContent = "RMS";
  $("th-rms").title = `Root-mean-square residual of the points to the plane, mm (flag > ${t.rms_mm} mm)`;
  $("th-border").textContent = "Border";
  $("th-border").title = `Median |plane − sensor depth| just outside the pane, mm (flag > ${t.border_jump_mm} mm)`;
  $("th-hull").textContent = "Hull";
  $("th-hull").title = `Share of the points' hull on the matched instance (flag < ${t.hull_ratio_min})`;
  const body = $("diagnostics").querySelector("tbody");
  body.replaceChildren();
  let verdicts = document.getElementById("verdict-list"); // the plane verdict per pane (issue 22)
  if (!verdicts) {
    verdicts = document.createElement("ul");
    verdicts.id = "verdict-list";
    verdicts.className = "verdict-list";
    verdicts.setAttribute("aria-label", "Plane verdict per pane");
    $("diagnostics").after(verdicts);
  }
  verdicts.replaceChildren();
  const byId = new Map(state.annotation.instances.filter((i) => i.mask_id).map((i) => [i.mask_id, i]));
  let flagged = 0;
  const warnings = [];
  for (const info of state.detail.instances) {
    const inst = byId.get(info.mask_id);
    const tr = document.createElement("tr");
    tr.dataset.maskId = String(info.mask_id);
    const name = `<span class="swatch-inline" style="color:${cssColor(info.mask_id)}">■</span> ${info.mask_id}`;
    if (!inst || !inst.points.length) {
      tr.innerHTML = `<td>${name}</td><td colspan="6" class="muted" style="text-align:left">not annotated (excluded from GT)</td>`;
      body.append(tr);
      continue;
    }
    const res = (inst.residuals_mm || []).filter((r) => r !== null).map(Math.abs);
    const max = res.length ? Math.max(...res) : null;
    const rmsBad = inst.rms_mm === null || inst.rms_mm > t.rms_mm;
    const borderBad = inst.border_jump_mm !== null && inst.border_jump_mm > t.border_jump_mm;
    const hullBad = inst.hull_ratio === null || inst.hull_ratio < t.hull_ratio_min
      || (inst.matched_id !== null && inst.matched_id !== inst.mask_id);
    const bad = rmsBad || borderBad || hullBad || !inst.ok || (inst.warnings || []).length > 0;
    if (bad) { flagged += 1; tr.className = "flagged"; }
    const hull = inst.hull_ratio === null ? "—"
      : `${inst.hull_ratio.toFixed(2)}${inst.matched_id !== inst.mask_id ? ` → ${inst.matched_id ?? "none"}` : ""}`;
    tr.innerHTML = `<td>${name}</td><td>${inst.points.length}</td>`
      + `<td class="${rmsBad ? "flag" : ""}">${fmt(inst.rms_mm)}</td>`
      + `<td>${fmt(max)}</td>`
      + `<td class="${borderBad ? "flag" : ""}">${fmt(inst.border_jump_mm)}</td>`
      + `<td class="${hullBad ? "flag" : ""}">${hull}</td>`
      + `<td class="source source-${sourceOf(inst)}" title="${SOURCE_TITLES[sourceOf(inst)]}">${sourceOf(inst)}</td>`;
    // the plane verdict (issue 22, the server's `ok`), one line per pane under the table
    const fb = fitFeedback(inst, inst.points.length);
    const item = document.createElement("li");
    item.dataset.verdictFor = String(info.mask_id);
    const label = document.createElement("span");
    label.className = "swatch-inline";
    label.style.color = cssColor(info.mask_id);
    label.textContent = "■";
    const verdict = document.createElement("span");
    verdict.className = "verdict " + (inst.ok ? "verdict-ok" : "verdict-bad");
    verdict.textContent = inst.ok ? "plane fits" : `not ok: ${fb.warnings.length
      ? fb.warnings.map((w) => w.code.replaceAll("_", " ")).join(", ") : "no plane"}`;
    item.title = inst.ok ? "The plane verdict: every point lies on the plane within the sensor's "
      + "noise at its depth, the frame meets it and the hull matches"
      : fb.warnings.map((w) => w.text).join(" ") || "no plane could be fitted";
    item.append(label, ` ${info.mask_id}: `, verdict);
    verdicts.append(item);
    tr.title = bad ? "Suspicious plane: check the flagged values" : "Plane looks consistent";
    body.append(tr);
    for (const w of fb.warnings) warnings.push(`Instance ${info.mask_id}: ${w.text}`);
  }
  const summary = $("flag-summary");
  const annotated = state.annotation.instances.filter((i) => i.points.length).length;
  summary.textContent = !annotated ? "Nothing is annotated yet."
    : flagged ? `${flagged} suspicious plane${flagged === 1 ? "" : "s"} (flagged ⚑). Values in mm.`
      : "All planes within the thresholds. Values in mm.";
  summary.className = "flag-summary " + (flagged || !annotated ? "bad" : "good");
  const ul = $("warn-list");
  ul.replaceChildren(...warnings.map((w) => { const li = document.createElement("li"); li.textContent = w; return li; }));
  return flagged;
}

async function renderReviews() {
  const list = await api(sampleUrl(state.stem, "/reviews"));
  state.reviews = list;
  if (state.user) renderDecision();
  const ul = $("reviews");
  ul.replaceChildren();
  if (!list.length) { ul.innerHTML = '<li class="muted">none</li>'; return; }
  for (const r of list) {
    const li = document.createElement("li");
    li.textContent = `${r.decision === "accept" ? "✓ accepted" : "✗ rejected"} v${r.version}`
      + ` by ${r.reviewer || "?"}, ${formatTime(r.created_at)}`
      + `${r.reason ? " — " + r.reason : ""}${r.comment ? ": " + r.comment : ""}`;
    ul.append(li);
  }
}

function renderDecision() {
  const role = state.user.role;
  const note = $("decision-note");
  const controls = $("decision-controls");
  if (!ROLE_CAN.review(role)) {
    controls.hidden = true;
    note.hidden = false;
    note.textContent = `Your role (${role}) cannot accept or reject; reviewers and admins can.`;
    $("next-review").hidden = $("prev-review").hidden = true;
    return;
  }
  const status = state.annotation.status;
  const open = status === "labeled";
  controls.hidden = !open;
  note.hidden = open;
  note.textContent = open ? "" : decisionNote(status);
}

/** Why there is nothing to decide, as the reviewer would say it. */
function decisionNote(status) {
  const last = state.reviews[0];
  if ((status === "accepted" || status === "rejected") && last) {
    const who = last.reviewer && last.reviewer === state.user.name ? "you" : (last.reviewer || "a reviewer");
    const verb = last.decision === "accept" ? "Accepted" : "Rejected";
    return `${verb} by ${who} at ${shortTime(last.created_at)}`
      + (last.reason ? ` (${last.reason})` : "") + ".";
  }
  if (status === "accepted") return "Accepted.";
  if (status === "rejected") return "Rejected: waiting for the annotator's rework.";
  if (status === "in_progress") return "In progress: the annotator has not submitted it for review yet.";
  return "Not annotated yet: nothing to review.";
}

async function decide(decision) {
  const reason = $("reason").value;
  const comment = $("comment").value.trim();
  if (decision === "reject" && !reason) {
    dropReasonHint();
    reasonHint = toast("Choose a reason to reject.", "info", 4000);
    $("reason").focus();
    return;
  }
  $("accept").disabled = $("reject").disabled = true;
  try {
    const res = await api(sampleUrl(state.stem, "/review"), {
      method: "POST",
      body: { decision, reason: decision === "reject" ? reason : null, comment: comment || null,
              version: state.annotation.version },
    });
    dropReasonHint();
    state.annotation.status = res.status;
    renderFacts();
    renderDecision();
    await renderReviews(); // then the note names the decision just made
    $("view-rgb").focus({ preventScroll: true }); // the keys (N, P) go to the page again
    if (state.autoNext) await goOnAfter(res.status);
    else toast(`${state.stem} ${res.status}.`, "ok", 3000);
  } catch (err) {
    showError(err);
  } finally {
    $("accept").disabled = $("reject").disabled = false;
  }
}

/** N / P: the next / previous sample of the list this page came from (labeled by default). */
async function go(direction) {
  try {
    const status = state.statusFilter || "labeled";
    const stem = await neighbour(state.stem, direction, { status });
    if (!stem) {
      toast(direction > 0 ? "No later sample in this list." : "No earlier sample in this list.", "info", 3000);
      return;
    }
    location.assign(pageUrl("review", stem, { status }));
  } catch (err) { showError(err); }
}

/** The sample a reviewer goes on to: the next labeled one after this (in stem order),
 * else the first labeled one; null when nothing else waits for review. */
async function nextWaiting() {
  const after = await neighbour(state.stem, +1, { status: "labeled" });
  if (after) return after;
  const list = await api("/api/samples?status=labeled&limit=2");
  return list.items.map((s) => s.stem).find((s) => s !== state.stem) || null;
}

/** After a decision (auto-advance on): say it, then open the next sample waiting for
 * review after AUTO_NEXT_MS ("Stay" or switching the setting off keeps this page). */
async function goOnAfter(status) {
  const note = $("auto-next-note");
  const next = await nextWaiting();
  note.replaceChildren();
  note.hidden = false;
  if (!next) {
    note.textContent = `${state.stem} ${status}. No other sample waits for review.`;
    return;
  }
  const msg = `${state.stem} ${status}.`;
  note.append(`${msg} Next: ${next} in ${AUTO_NEXT_MS / 1000} s `);
  const stay = document.createElement("button");
  stay.type = "button";
  stay.id = "auto-next-stay";
  stay.textContent = "Stay here";
  stay.title = "Stay on this sample (switch the setting below off to always stay)";
  stay.addEventListener("click", cancelAutoNext);
  note.append(stay);
  clearTimeout(autoTimer);
  autoTimer = setTimeout(() => {
    sessionStorage.setItem(CARRY_KEY, `${msg} This is the next sample waiting for review.`);
    location.assign(pageUrl("review", next, { status: "labeled" }));
  }, AUTO_NEXT_MS);
}

function cancelAutoNext() {
  clearTimeout(autoTimer);
  autoTimer = null;
  $("auto-next-note").hidden = true;
}

function canDecide() {
  return ROLE_CAN.review(state.user.role) && state.annotation.status === "labeled";
}

function onKey(ev) {
  const help = $("help-dialog");
  if (help.open) {
    if (ev.key === "?" || ev.key === "Escape") { ev.preventDefault(); help.close(); }
    return;
  }
  const inForm = ev.target === $("reason") || ev.target === $("comment");
  if (inForm && ev.key === "Enter" && (ev.ctrlKey || ev.metaKey)) { ev.preventDefault(); decide("reject"); return; }
  if (inForm && ev.key === "Escape") { ev.preventDefault(); $("view-rgb").focus({ preventScroll: true }); return; }
  if (isTyping(ev) || ev.ctrlKey || ev.metaKey || ev.altKey) return;
  switch (ev.key) {
    case "a": case "A":
      if (canDecide()) { ev.preventDefault(); decide("accept"); }
      break;
    case "r": case "R":
      if (canDecide()) { ev.preventDefault(); $("reason").focus(); }
      break;
    case "n": case "N": ev.preventDefault(); go(+1); break;
    case "p": case "P": ev.preventDefault(); go(-1); break;
    case "0": rgbView.fit(); break;
    case "?": ev.preventDefault(); help.showModal(); break;
    default: break;
  }
}

async function nextInQueue() {
  try {
    const list = await api("/api/samples?status=labeled&limit=2");
    const next = list.items.find((s) => s.stem !== state.stem);
    if (!next) { toast("No other sample is waiting for review.", "info", 3000); return; }
    location.assign(pageUrl("review", next.stem, { status: "labeled" }));
  } catch (err) { showError(err); }
}

async function main() {
  state.stem = stemFromLocation("review");
  if (!state.stem) { // the top bar's Review: the first sample waiting for review
    const list = await api("/api/samples?status=labeled&limit=1");
    location.replace(list.items.length ? pageUrl("review", list.items[0].stem, { status: "labeled" })
      : "/queue?status=labeled");
    return;
  }
  $("sample-stem").textContent = state.stem;
  document.title = `GlassRecon · review ${state.stem}`;
  $("annotate-link").href = pageUrl("annotate", state.stem, carriedParams(location.search));
  // the 3D view gets the prior and alignment request this page was opened with (if any)
  $("viser-link").href = viewerUrlFromPage(state.stem, location.search);
  if (state.statusFilter) $("queue-link").href = `/queue?status=${encodeURIComponent(state.statusFilter)}`;

  rgbView = new CanvasView($("view-rgb"), makeDelegate("rgb"));
  depthView = new CanvasView($("view-depth"), makeDelegate("depth"));
  rgbView.link(depthView);

  const [user, info, detail, annotation] = await Promise.all([
    initHeader(), meta(), api(sampleUrl(state.stem)), api(sampleUrl(state.stem, "/annotation")),
  ]);
  Object.assign(state, { user, meta: info, detail, annotation });
  if (info.review_thresholds) Object.assign(state.thresholds, info.review_thresholds);
  for (const r of info.reject_reasons || []) {
    const opt = document.createElement("option");
    opt.value = r; opt.textContent = r;
    $("reason").append(opt);
  }
  const kinds = ["gt", "raw", ...(detail.has_completed ? ["completed"] : []),
                 ...(detail.priors || []).map((p) => `prior-${p}`)];
  for (const k of kinds) {
    const opt = document.createElement("option");
    opt.value = k;
    opt.textContent = DEPTH_LABELS[k] || `Prior: ${k.slice(6)}`;
    $("depth-kind").append(opt);
  }
  rgbView.setImageSize(detail.width, detail.height);
  depthView.setImageSize(detail.width, detail.height);
  renderFacts();
  renderDiagnostics();
  renderDecision();

  $("opacity").addEventListener("input", (e) => { state.opacity = Number(e.target.value) / 100; rgbView.invalidate(); });
  $("depth-kind").addEventListener("change", (e) => showDepth(e.target.value).catch(showError));
  $("accept").addEventListener("click", () => decide("accept"));
  $("reject").addEventListener("click", () => decide("reject"));
  $("reason").addEventListener("change", dropReasonHint);
  const auto = $("auto-next");
  auto.checked = state.autoNext;
  auto.addEventListener("change", () => {
    state.autoNext = auto.checked;
    localStorage.setItem(AUTO_NEXT_KEY, String(auto.checked));
    if (!auto.checked) cancelAutoNext();
  });
  const carried = sessionStorage.getItem(CARRY_KEY);
  if (carried) { sessionStorage.removeItem(CARRY_KEY); toast(carried, "ok", 5000); }
  $("next-review").addEventListener("click", nextInQueue);
  window.addEventListener("keydown", onKey);
  $("prev-review").addEventListener("click", () => go(-1));
  $("review-help").addEventListener("click", () => $("help-dialog").showModal());
  $("help-close").addEventListener("click", () => $("help-dialog").close());
  const fixed = $("fixed-range");
  fixed.checked = state.fixedRange;
  fixed.addEventListener("change", () => {
    state.fixedRange = fixed.checked;
    localStorage.setItem(FIXED_KEY, String(fixed.checked));
    showDepth(state.depthKind).catch(showError);
  });

  await Promise.all([
    loadBitmap(detail.urls?.rgb || sampleUrl(state.stem, "/rgb.png")).then((b) => { state.rgb = b; rgbView.invalidate(); }),
    loadMaskIds(detail).then((m) => { state.layers = overlayLayers(m); rgbView.invalidate(); }),
    showDepth(detail.has_gt || annotation.version > 0 ? "gt" : "raw"),
    loadSensorDepth(detail).then((d) => { state.depth = d; }).catch(() => {}),
    renderReviews(),
  ]);
  document.body.dataset.ready = "true";
}

window.glassrecon = { state, get views() { return [rgbView, depthView]; } };

main().catch(showError);
