// The annotation page's wiring: click frame points around each glass pane, see the plane
// fit live, autosave with optimistic versioning (409 = someone else saved first). The parts:
// the page store (store.js), the tools (tools/: points, polygon, brush, eraser, segment,
// through tools/registry.js), the mask (mask_tools.js), the one save path (save.js), the
// instance list (instance_list.js), the backgrounds (backgrounds.js), the suggestions
// (suggestions.js) and the one keyboard handler below.

import {
  api, initHeader, isTyping, meta, neighbour, pageUrl, ROLE_CAN, sampleUrl,
  showError, statusBadge, stemFromLocation, toast,
} from "./api.js";
import { Backgrounds } from "./backgrounds.js";
import { CanvasView } from "./canvas_view.js";
import { loadMaskIds, loadSensorDepth, snapPoint } from "./depth.js";
import { AnnotationModel } from "./editor.js";
import { History } from "./history.js";
import { renderInstances } from "./instance_list.js";
import { clamp, MaskTools } from "./mask_tools.js";
import { carriedParams, viewerUrlFromPage } from "./request.js";
import { renderReviewNote } from "./review_note.js";
import { Saver } from "./save.js";
import { createStore } from "./store.js";
import { confirmSubmit, panesToConfirm } from "./submit_confirm.js";
import { Suggestions } from "./suggestions.js";
import { plural } from "./text.js";
import { brushTool, wireBrushSize } from "./tools/brush.js";
import { eraserTool } from "./tools/eraser.js";
import { pointsTool, RING_PX, SNAP_PX } from "./tools/points.js";
import { polygonTool } from "./tools/polygon.js";
import { ToolRegistry } from "./tools/registry.js";
import { segmentTool } from "./tools/segment.js";
import { loadEditSessions } from "./edit_sessions.js";
import { clearStatusOnNewWork } from "./status_line.js";
import { applyHidden, guardLocked, InstanceFlags, stopStrokesOnLocked } from "./visibility.js";

export { RING_PX, SNAP_PX };

const FIT_DELAY_MS = 200;
/** localStorage key of "After submit, open the next sample" (default on). */
const SUBMIT_NEXT_KEY = "glassrecon.annotate.submitNext";

const $ = (id) => document.getElementById(id);

/** What the page's parts share; written only with store.set (store.js). */
const store = createStore({
  stem: null,
  detail: null,
  user: null,
  meta: null, // GET /api/meta: segmentation on or off (the segment tool)
  model: null, // the points (AnnotationModel)
  version: 0, // the one version counter of both PUTs (save.js)
  status: "unlabeled",
  editable: false,
  readonlyReason: "",
  selectedId: null,
  selectedPoint: null, // {id, index}
  fits: new Map(), // mask_id -> fit
  instances: [], // the panes' pixel counts (the mask's stats)
  depth: null,
  mask: null, // the composite id map of the mask being edited
  opacity: 0.35,
  snap: true,
  tool: "points",
});

const page = {
  statusFilter: new URLSearchParams(location.search).get("status") || "",
  unmatched: [], // saved instances without a mask id: not editable here, saved unchanged
  fitSeq: 0,
  fitTimer: 0,
  refusedAt: null, // editMark() when a click was refused (not an edit: nothing to undo)
  historySteps: 0, // events of the shared points + masks history (records, undos, redos)
  reviews: [],
};

let view = null;
const history = new History();
let suggestions = null; // suggested frame points (suggestions.js)
const flags = new InstanceFlags(); // per-instance hide and lock (visibility.js)

const info = (text) => { $("snap-info").textContent = text; };
const tools = new ToolRegistry({ store, toast, info });

function select(id, { point = null } = {}) {
  if (id === null || id === undefined) { store.set({ selectedId: null, selectedPoint: null }); return; }
  if (!store.model.points.has(id)) return;
  store.set({ selectedId: id, selectedPoint: point === null ? null : { id, index: point } });
}

const masks = new MaskTools({
  store, api, sampleUrl, toast, snapPoint, snapPx: SNAP_PX, history, select, info,
  edited: () => { saver.render(); saver.schedule(); scheduleFit(); },
});

const saver = new Saver({
  store, masks, api, sampleUrl, toast, showError, bodyInstances, setStatus,
  maskSaved: () => { scheduleFit(); suggestions?.load(); }, // the new panes fit now, their suggestions follow
  saved: onSaved, submitted: afterSubmit, reload: reloadAnnotation,
});

const backgrounds = new Backgrounds({ store, get view() { return view; }, api, sampleUrl, toast, showError });

/** What every tool gets: the store, the mask, the view and the page's actions. */
const toolCtx = {
  store, masks, history, api, sampleUrl, toast, showError, select, info,
  get view() { return view; },
  refused: () => { page.refusedAt = editMark(); },
  flags,
  focusView: () => $("view").focus({ preventScroll: true }),
  showCursor,
};
const points = tools.register(pointsTool(toolCtx));
tools.register(polygonTool(toolCtx));
tools.register(brushTool(toolCtx));
tools.register(eraserTool(toolCtx));
const segment = tools.register(segmentTool(toolCtx));

// ------------------------------------------------------------------ drawing

/** The page's layers under the active tool: background, mask overlay, points, ghosts. */
const layers = {
  drawImage(ctx, v) {
    backgrounds.drawImage(ctx);
    masks.drawImage(ctx, v);
  },
  draw(ctx, v) {
    if (!store.model) return;
    v.drawCrosshair(ctx); // under the points and labels
    points.drawLayer(ctx, v);
    suggestions?.draw(ctx, v); // ghost points of panes without points
  },
  hover(u, v) { showCursor(u, v); }, // (the points tool shows a dragged point's pixel instead)
  viewChanged(v) { $("zoom-level").textContent = `${Math.round(v.scale * 100)}%`; },
};

/** The status bar: pixel, sensor depth and glass under the cursor. */
function showCursor(u, v) {
  if (u === null) {
    $("cursor-pos").textContent = "u —, v —";
    $("cursor-depth").textContent = "sensor depth —";
    $("cursor-instance").textContent = "—";
    return;
  }
  $("cursor-pos").textContent = `u ${u}, v ${v}`;
  $("cursor-depth").textContent = store.depth ? `sensor depth ${store.depth.describe(u, v)}` : "sensor depth —";
  const id = store.mask ? store.mask.ids[v * store.mask.width + u] : 0;
  $("cursor-instance").textContent = id ? `inside glass ${id}` : "not glass";
}

function render() {
  if (!store.model) return;
  renderInstances({ store, select, flags, decorate: (list) => suggestions?.decorate(list) });
  updateButtons();
  view?.invalidate();
}

function updateButtons() {
  const e = store.editable;
  $("undo").disabled = !e || !store.model.canUndo;
  $("redo").disabled = !e || !store.model.canRedo;
  $("delete-point").disabled = !e || !store.selectedPoint;
  $("save").disabled = !e;
  $("submit").disabled = !e;
  masks.renderPanel();
}

// ------------------------------------------------------------------ fit

function scheduleFit() {
  clearTimeout(page.fitTimer);
  page.fitTimer = setTimeout(runFit, FIT_DELAY_MS);
}

/** Request body instances: the edited ones, plus saved ones without a mask id (kept as is). */
function bodyInstances() {
  const all = [...store.model.toJSON(), ...page.unmatched];
  return suggestions ? suggestions.withSources(all) : all;
}

async function runFit() {
  const instances = bodyInstances();
  const seq = ++page.fitSeq;
  if (!instances.length) { store.set({ fits: new Map() }); return; }
  try {
    const resp = await api(sampleUrl(store.stem, "/fit"), { method: "POST", body: { instances } });
    if (seq !== page.fitSeq) return; // a newer fit is on its way
    const fits = new Map();
    resp.instances.forEach((fit, i) => { if (instances[i].mask_id) fits.set(instances[i].mask_id, fit); });
    store.set({ fits });
  } catch (err) {
    if (seq === page.fitSeq) showError(err);
  }
}

// ------------------------------------------------------------------ save and submit

/** Submit for review, asking first when a pane's plane is not ok (submit_confirm.js). */
async function submitChecked() {
  clearTimeout(page.fitTimer);
  await runFit(); // the verdict of the points as they are now
  const keyOf = (k) => store.model.ids.indexOf(k) + 1;
  const panes = panesToConfirm(store.model.ids.map((id) => (
    { id, n: store.model.get(id).length, fit: store.fits.get(id) })), { keyOf });
  if (panes.length && !(await confirmSubmit(panes))) return;
  saver.save({ submit: true });
}

/** After an explicit submit: the next sample that still needs this person's work, however
 * this one was opened (unless the setting says stay), as CVAT and Label Studio do
 * (GET /api/samples/{stem}/next: unlabeled, their own in progress, rejected back to them). */
function afterSubmit() {
  if (!$("submit-next").checked) {
    toast(`${store.stem} submitted for review.`, "ok", 3000);
    return;
  }
  api(sampleUrl(store.stem, "/next")).then((next) => {
    if (!next.stem) {
      toast(`${store.stem} submitted. That was the last sample that needs your work.`, "ok", 6000);
      return;
    }
    if (saver.pointsDirty) return; // edited meanwhile: stay
    location.assign(pageUrl("annotate", next.stem, { status: page.statusFilter }));
  }).catch(showError);
}

/** An edit that would change a locked instance was refused (visibility.js). */
function refusedLocked(id) {
  toast(`Instance ${id} is locked: nothing was changed. Unlock it (the lock in the instance list) to edit it.`,
        "info", 4000);
  page.refusedAt = editMark(); // not an edit: Ctrl+Z must not undo a real one
}

function onSaved() {
  loadEditSessions(store.stem, $("edit-history")); // each save is one more autosave
  renderReviewNote($("review-note"), page.reviews, { version: store.version, me: store.user.name, status: store.status });
  backgrounds.groundTruthChanged();
}

function setStatus(status) {
  store.set({ status });
  $("sample-status").replaceChildren(statusBadge(status));
}

function loadUnmatched(ann) {
  page.unmatched = ann.instances.filter((i) => !i.mask_id)
    .map((i) => ({ mask_id: null, points: i.points.map((p) => [p[0], p[1]]), source: i.source || "manual" }));
  if (page.unmatched.length) {
    const n = page.unmatched.reduce((a, i) => a + i.points.length, 0);
    const k = page.unmatched.length;
    toast(`${plural(k, "saved instance")} ${k === 1 ? "matches" : "match"} no glass instance (${plural(n, "point")}): `
      + `${k === 1 ? "it is" : "they are"} kept unchanged but cannot be edited here.`, "info", 8000);
  }
}

/** The saved annotation into the page (at start, and after "Reload theirs"). */
function loadAnnotation(ann) {
  store.set({ version: ann.version });
  setStatus(ann.status);
  loadUnmatched(ann);
  store.model.load(ann.instances.filter((i) => i.mask_id).map((i) => ({ mask_id: i.mask_id, points: i.points })));
  suggestions?.loadSaved(ann.instances);
  saver.markLoaded();
  const fits = new Map();
  ann.instances.forEach((i) => { if (i.mask_id) fits.set(i.mask_id, i); });
  store.set({ fits, selectedPoint: null });
}

async function reloadAnnotation() {
  await masks.reload();
  for (const t of tools.list) t.reset?.();
  loadAnnotation(await api(sampleUrl(store.stem, "/annotation")));
  render();
  saver.render();
  scheduleFit();
}

async function go(direction) {
  try {
    if (store.editable && saver.state() === "unsaved") await saver.save();
    if (saver.conflict) { toast("Resolve the conflict first.", "info"); return; }
    const stem = await neighbour(store.stem, direction, { status: page.statusFilter || undefined });
    if (!stem) { toast(direction > 0 ? "This is the last sample." : "This is the first sample.", "info", 3000); return; }
    location.assign(pageUrl("annotate", stem, { status: page.statusFilter }));
  } catch (err) { showError(err); }
}

// ------------------------------------------------------------------ undo and keys

/** Where the one history of points and masks stands: it changes with every edit, undo
 * or redo of either (the points' revision, and the shared history's events for masks). */
function editMark() { return `${store.model.revision}:${page.historySteps}`; }

/** Undo the last edit (points or masks); right after a refused click (which changed
 * nothing) the first undo only says so, so that it never takes back a real edit the user
 * did not mean. */
function undo() {
  if (!store.editable) return false;
  if (page.refusedAt !== null && page.refusedAt === editMark()) {
    page.refusedAt = null;
    info("nothing undone: that click added no point (Ctrl+Z again: the last edit)");
    return false;
  }
  page.refusedAt = null;
  return store.model.undo();
}

function redo() { if (store.editable) store.model.redo(); }

function setOpacity(x) {
  store.set({ opacity: clamp(x, 0, 1) });
  $("opacity").value = String(Math.round(store.opacity * 100));
  $("opacity-value").textContent = `${Math.round(store.opacity * 100)}%`;
  view.invalidate();
}

/** The page's one keyboard handler: dialogs, undo / redo, then the active tool and the
 * tool keys (tools/registry.js), the instance keys (mask_tools.js), the view's Space, the
 * points' keys and the page's own. */
function onKey(ev) {
  if ($("conflict-dialog").open || $("submit-confirm")?.open) return;
  if ($("help-dialog").open) {
    if (ev.key === "?" || ev.key === "Escape") { ev.preventDefault(); $("help-dialog").close(); }
    return;
  }
  if (isTyping(ev)) return;
  const ctrl = ev.ctrlKey || ev.metaKey;
  const key = ev.key;
  if (ctrl && (key === "z" || key === "Z")) { ev.preventDefault(); if (ev.shiftKey) redo(); else undo(); return; }
  if (ctrl && (key === "y" || key === "Y")) { ev.preventDefault(); redo(); return; }
  if (ctrl && key === "Enter") { ev.preventDefault(); if (store.editable) submitChecked(); return; } // Label Studio's key
  if (view.keyDown(ev)) return;
  if (ctrl || ev.altKey) return;
  if (ev.target instanceof HTMLButtonElement && (key === "Enter" || key === " ")) return;
  if (tools.onKey(ev) || masks.onKey(ev)) { ev.preventDefault(); return; }
  if (/^[1-9]$/.test(key)) {
    const id = store.model.ids[Number(key) - 1];
    if (id !== undefined) select(id);
    return;
  }
  if (points.onPointKey(ev)) { ev.preventDefault(); return; }
  switch (key) {
    case "Enter": ev.preventDefault(); if (ev.shiftKey) submitChecked(); else saver.save(); break;
    case "n": case "N": go(+1); break;
    case "p": case "P": go(-1); break;
    case "b": case "B": backgrounds.cycle(); break;
    case "[": setOpacity(store.opacity - 0.1); break;
    case "]": setOpacity(store.opacity + 0.1); break;
    case "+": case "=": view.zoomBy(1.25); break;
    case "-": case "_": view.zoomBy(0.8); break;
    case "0": view.fit(); break;
    case "?": ev.preventDefault(); $("help-dialog").showModal(); break;
    case "a": case "A": if (suggestions && store.editable) suggestions.onKey(ev); break;
    case "Escape": store.set({ selectedPoint: null }); break;
    default: break;
  }
}

// ------------------------------------------------------------------ start

function readonlyReason(user, status) {
  if (!ROLE_CAN.annotate(user.role)) return `Read-only: your role (${user.role}) cannot edit annotations.`;
  if (status === "accepted" && user.role !== "admin") return "Read-only: this sample is accepted; only an admin can change it.";
  return "";
}

function wireControls() {
  backgrounds.wire();
  saver.wire();
  segment.wire();
  masks.attach(view);
  wireBrushSize(view);
  tools.buildToolbar($("mask-tools"));
  tools.buildHelp($("tool-help"));
  $("opacity").addEventListener("input", (e) => setOpacity(Number(e.target.value) / 100));
  $("snap").addEventListener("change", (e) => { store.set({ snap: e.target.checked }); view.invalidate(); });
  $("zoom-in").addEventListener("click", () => view.zoomBy(1.25));
  $("zoom-out").addEventListener("click", () => view.zoomBy(0.8));
  $("zoom-fit").addEventListener("click", () => view.fit());
  $("undo").addEventListener("click", () => undo());
  $("redo").addEventListener("click", () => redo());
  $("delete-point").addEventListener("click", () => points.deleteSelected());
  $("save").addEventListener("click", () => saver.save());
  $("submit").addEventListener("click", () => submitChecked());
  $("help").addEventListener("click", () => $("help-dialog").showModal());
  $("help-close").addEventListener("click", () => $("help-dialog").close());
  const next = $("submit-next");
  next.checked = localStorage.getItem(SUBMIT_NEXT_KEY) !== "false";
  next.addEventListener("change", () => localStorage.setItem(SUBMIT_NEXT_KEY, String(next.checked)));
  $("prev-sample").addEventListener("click", () => go(-1));
  $("next-sample").addEventListener("click", () => go(+1));
  window.addEventListener("keydown", onKey);
  window.addEventListener("keyup", (ev) => view.keyUp(ev));
}

async function main() {
  const stem = stemFromLocation("annotate");
  if (!stem) { location.replace("/queue"); return; }
  store.set({ stem });
  $("sample-stem").textContent = stem;
  // the address bar names the sample shown, in one form (a path link /annotate/<stem> too)
  const canonical = pageUrl("annotate", stem, Object.fromEntries(new URLSearchParams(location.search)));
  if (location.pathname + location.search !== canonical) {
    window.history.replaceState(window.history.state, "", canonical + location.hash);
  }
  document.title = `GlassRecon · annotate ${stem}`;
  $("review-link").href = pageUrl("review", stem, { status: "", ...carriedParams(location.search) });
  // the 3D view gets the prior and alignment request this page was opened with (if any)
  $("viser-link").href = viewerUrlFromPage(stem, location.search);
  if (page.statusFilter) $("queue-link").href = `/queue?status=${encodeURIComponent(page.statusFilter)}`;
  history.onChange(() => { page.historySteps += 1; }); // a mask edit after a refused click
  view = new CanvasView($("view"), tools.delegate(layers), { keys: false });
  clearStatusOnNewWork($("snap-info"), $("view"));
  stopStrokesOnLocked(flags, $("view"), () => store.selectedId, refusedLocked);

  const [user, metaInfo, detail, ann, reviews] = await Promise.all([
    initHeader(), meta(), api(sampleUrl(stem)), api(sampleUrl(stem, "/annotation")),
    api(sampleUrl(stem, "/reviews")).catch(() => []),
  ]);
  page.reviews = reviews;
  renderReviewNote($("review-note"), reviews, { version: ann.version, me: user.name, status: ann.status });
  loadEditSessions(stem, $("edit-history"));
  const reason = readonlyReason(user, ann.status);
  const ids = (detail.instances || []).map((i) => i.mask_id);
  const model = new AnnotationModel(ids);
  model.useHistory(history);
  guardLocked(flags, { points: model, refused: refusedLocked });
  applyHidden(flags, { points: model });
  flags.onChange(() => render());
  store.set({ user, meta: metaInfo, detail, instances: detail.instances || [], editable: !reason,
              readonlyReason: reason, model, selectedId: ids.length ? ids[0] : null });
  $("readonly-banner").hidden = !reason;
  $("readonly-banner").textContent = reason;
  document.body.classList.toggle("readonly", !!reason);
  wireControls();
  tools.activate("points", { quiet: true });

  suggestions = new Suggestions({ stem, model, selectedId: () => store.selectedId,
                                  editable: () => store.editable, onChange: render,
                                  hidden: (id) => flags.isHidden(id), locked: (id) => flags.isLocked(id) });
  loadAnnotation(ann);
  suggestions.load();
  model.onChange((kind) => {
    if (kind === "undo" || kind === "redo") {
      info(kind === "undo" ? "undone" : "redone");
      const sp = store.selectedPoint;
      if (sp && sp.index >= model.count(sp.id)) store.set({ selectedPoint: null });
      for (const t of tools.list) t.reset?.();
    }
    render();
    saver.render();
    scheduleFit();
    if (saver.pointsDirty) saver.schedule();
  });
  store.subscribe(render, ["selectedId", "selectedPoint", "fits", "instances", "editable"]);

  view.setImageSize(detail.width, detail.height);
  backgrounds.fillSelect();
  render();
  saver.render();

  const rgb = backgrounds.loadRgb();
  const mask = loadMaskIds(detail).then(async (m) => {
    store.set({ mask: m });
    await masks.load(detail, m); // the overlay, editable
    guardLocked(flags, { masks: masks.model, refused: refusedLocked });
    applyHidden(flags, { masks: masks.model });
    view.invalidate();
  });
  const depth = loadSensorDepth(detail).then((d) => { store.set({ depth: d }); });
  await Promise.all([rgb, mask, depth.catch((err) => {
    toast(`Sensor depth unavailable (no snapping, no depth under the cursor): ${err.message}`, "error");
  })]);
  $("loading").hidden = true;
  document.body.dataset.ready = "true";
  if (store.model.total()) scheduleFit();
}

// for tests and the browser console (state: the store's getters)
window.glassrecon = { state: store, store, tools, flags, get view() { return view; }, masks,
                      get suggestions() { return suggestions; }, save: (o) => saver.save(o), SNAP_PX, RING_PX };

main().catch((err) => {
  $("loading").textContent = `Could not load the sample: ${err.message}`;
  showError(err);
});
