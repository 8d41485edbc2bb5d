// The annotate page's glass mask: the MaskModel (mask_layer.js) being edited, sharing the
// page's one undo / redo History, and the edits every mask tool (static/js/tools/) uses:
// a new shape as an instance, a new or deleted instance, an outline as frame points. The
// composite id map and the instances' pixel counts go to the page store (`mask`,
// `instances`). The mask is saved by the page's one save path (save.js) with
// `requestBody()` / `afterSave()`.

import { loadMaskIds } from "./depth.js";
import { MaskModel } from "./mask_layer.js";
import { plural } from "./text.js";
import { outlinePoints } from "./tools/outline.js";

const MAX_FRAME_POINTS = 12;
/** Outline points: none closer to another than this (image pixels). */
const MIN_GAP_PX = 10;
const PUSH_PX = 12;

const $ = (id) => document.getElementById(id);

export function clamp(x, lo, hi) { return Math.max(lo, Math.min(hi, x)); }

export class MaskTools {
  /**
   * ctx: {store, api, sampleUrl, toast, snapPoint, snapPx, history,
   * select(id), info(text), changed(kind), edited(kind)}.
   */
  constructor(ctx) {
    this.ctx = ctx;
    this.store = ctx.store;
    this.model = null;
    this.live = null; // {id} of a brush stroke being painted (drawn from its bitmap)
    this.view = null;
    this._statsTimer = 0;
  }

  get editable() { return this.store.editable; }

  get segmentation() { return !!(this.store.meta && this.store.meta.segmentation); }

  /** The points' model (AnnotationModel) of the page. */
  get points() { return this.store.model; }

  // ---------------------------------------------------------------- loading and saving

  /** Load the sample's mask: GET .../mask, plus the id map for instances with holes. */
  async load(detail, idsMap) {
    this.model = new MaskModel(detail.width, detail.height);
    this.model.useHistory(this.ctx.history);
    const state = await this.ctx.api(this.ctx.sampleUrl(this.store.stem, "/mask"));
    this.model.load(state, idsMap);
    this.model.onChange((kind) => this._changed(kind));
    this._afterChange("load");
  }

  async reload() {
    if (!this.model) return;
    const state = await this.ctx.api(this.ctx.sampleUrl(this.store.stem, "/mask"));
    this.model.load(state, await loadMaskIds(this.store.detail));
    this._afterChange("load");
  }

  get dirty() { return !!this.model && this.model.dirty; }

  /** The body of PUT .../mask (the version is the save path's) and the snapshot saved. */
  async requestBody() {
    return { body: await this.model.requestBody(), saving: this.model._snapshot() };
  }

  /** After the PUT: the stored pixels (the server rasterised the polygons) for exact later rasters. */
  async afterSave(saving) {
    this.model.setSaved(saving, null);
    try {
      const ids = await loadMaskIds(this.store.detail);
      this.model.setSaved(saving, ids.ids);
      this._afterChange("saved");
    } catch (err) {
      console.warn("could not reload the saved mask", err);
    }
  }

  _changed(kind) {
    if (kind === "undo" || kind === "redo") this.ctx.info?.(kind === "undo" ? "undone" : "redone");
    this._afterChange(kind);
  }

  _afterChange(kind) {
    // the composite (snapping, instance under the cursor, pixel counts) follows soon after
    clearTimeout(this._statsTimer);
    const update = () => {
      if (!this.model) return;
      this.store.set({ mask: this.model.composite(), instances: this.model.stats() });
      this.ctx.changed?.(kind);
    };
    if (kind === "load") update();
    else this._statsTimer = setTimeout(update, 60);
    this.renderPanel();
    this.view?.invalidate();
    if (kind !== "load" && kind !== "saved") this.ctx.edited?.(kind);
  }

  // ---------------------------------------------------------------- edits

  selectedId() { return this.store.selectedId; }

  /** A new, empty instance (in the mask and the points), selected. Returns its id. */
  newInstance() {
    if (!this.editable || !this.model) return null;
    const id = this.model.nextId(this.points.ids);
    if (id === null) { this.ctx.toast("No free instance id (at most 254).", "error"); return null; }
    this.ctx.history.group(() => {
      this.model.addInstance(id, []);
      this.points.addInstance(id);
    });
    this.ctx.select(id);
    return id;
  }

  deleteInstance(id = this.selectedId()) {
    if (!this.editable || !this.model || id === null || id === undefined) return;
    const n = this.points.count(id);
    this.ctx.history.group(() => {
      this.model.removeInstance(id);
      this.points.removeInstance(id);
    });
    const next = this.points.ids[0];
    this.ctx.select(next === undefined ? null : next);
    this.ctx.info?.(`deleted instance ${id}${n ? ` and its ${plural(n, "point")}` : ""} (Ctrl+Z undoes)`);
  }

  /** The instance a new shape goes to: the selected one when it has no glass yet (or
   * `add`), else a new one. */
  targetFor(add) {
    const sel = this.selectedId();
    if (sel !== null && sel !== undefined && (add || this.model.isEmpty(sel))) {
      return { id: sel, create: !this.model.has(sel) };
    }
    const id = this.model.nextId(this.points.ids);
    return id === null ? null : { id, create: true };
  }

  /** Polygons as an instance (one undo step); returns its id or null. */
  addShape(polygons, { add = false } = {}) {
    const target = this.targetFor(add);
    if (!target) { this.ctx.toast("No free instance id (at most 254).", "error"); return null; }
    this.ctx.history.group(() => {
      if (target.create) this.model.addInstance(target.id, []);
      for (const p of polygons) this.model.addPolygon(target.id, p);
      this.points.addInstance(target.id);
    });
    this.ctx.select(target.id);
    return target.id;
  }

  /** A brushed or erased raster of instance `id` (one undo step with its points' entry). */
  setRaster(id, bitmap) {
    const stored = { id, kind: "raster", polygons: [], bitmap };
    this.ctx.history.group(() => {
      this.model.edit((m) => { m.set(id, stored); });
      this.points.addInstance(id);
    });
    if (id !== this.selectedId()) this.ctx.select(id);
  }

  /** The selected polygon instance's outline, pushed outward onto valid frame depth, as
   * its frame points: they REPLACE the pane's points (one undo step), spaced along the
   * outline, none within MIN_GAP_PX of another (tools/outline.js). */
  outlineToPoints(id = this.selectedId()) {
    if (!this.editable) return 0;
    const e = id !== null && this.model ? this.model.get(id) : null;
    if (!e || e.kind !== "poly" || !e.polygons.length) {
      this.ctx.toast("Select an instance drawn with the polygon tool first.", "info", 4000);
      return 0;
    }
    const poly = e.polygons.reduce((a, b) => (b.length > a.length ? b : a));
    const mask = this.model.composite();
    const depth = this.store.depth;
    const w = this.model.width, h = this.model.height;
    const points = outlinePoints(poly, {
      width: w, height: h, maxPoints: MAX_FRAME_POINTS, minGapPx: MIN_GAP_PX, pushPx: PUSH_PX,
      ok: (u, v) => mask.ids[v * w + u] === 0 && (!depth || depth.valid(u, v)),
      snap: (u, v) => (depth ? this.ctx.snapPoint(u, v, depth, mask, this.ctx.snapPx) : null),
    });
    if (!points.length) {
      this.ctx.toast("No valid frame depth next to this outline.", "info", 4000);
      return 0;
    }
    const old = this.points.count(id);
    const same = JSON.stringify(this.points.get(id)) === JSON.stringify(points);
    if (!same) {
      this.ctx.history.group(() => {
        this.points.addInstance(id);
        this.points.edit((pts) => { pts.set(id, points.map((p) => [p[0], p[1]])); });
      });
    }
    this.ctx.select(id);
    this.ctx.info?.(`${plural(points.length, "frame point")} from the outline of instance ${id}`
      + (old && !same ? ` replaced its ${old} (Ctrl+Z undoes)` : ""));
    return points.length;
  }

  // ---------------------------------------------------------------- drawing and panel

  /** The overlay (image space): every instance, the selected one's edge. */
  drawImage(ctx, view) {
    if (!this.model) return;
    this.model.draw(ctx, { opacity: this.store.opacity, selectedId: this.selectedId(), scale: view.scale,
                           live: this.live });
    ctx.globalAlpha = 1;
  }

  renderPanel() {
    const hint = $("mask-hint");
    if (!hint || !this.model) return;
    const n = this.model.ids().filter((id) => !this.model.isEmpty(id)).length;
    hint.hidden = n > 0;
    hint.textContent = "No glass marked yet: draw each pane with the polygon (G), brush (D) "
      + (this.segmentation ? "or segment (S) tool." : "tool.");
    const sel = this.selectedId();
    $("delete-instance").disabled = !this.editable || sel === null || sel === undefined;
    $("new-instance").disabled = !this.editable;
    const e = sel !== null ? this.model.get(sel) : null;
    $("outline-points").disabled = !this.editable || !e || e.kind !== "poly" || !e.polygons.length;
  }

  attach(view) {
    this.view = view;
    $("new-instance").addEventListener("click", () => this.newInstance());
    $("delete-instance").addEventListener("click", () => this.deleteInstance());
    $("outline-points").addEventListener("click", () => this.outlineToPoints());
  }

  /** The instance keys (any tool): I, F, Shift+Delete. True when used. */
  onKey(ev) {
    if (!this.model || ev.ctrlKey || ev.metaKey || ev.altKey) return false;
    const lower = ev.key.length === 1 ? ev.key.toLowerCase() : ev.key;
    if (lower === "i" && !ev.shiftKey) { this.newInstance(); return true; }
    if (lower === "f" && !ev.shiftKey) { this.outlineToPoints(); return true; }
    if (ev.key === "Delete" && ev.shiftKey) { this.deleteInstance(); return true; }
    return false;
  }
}
