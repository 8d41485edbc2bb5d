// The annotate page's mask tools: polygon, brush, eraser and segment (Segment Anything
// proposals), next to the points tool of annotate.js; the tool bar, the instance buttons,
// their shortcuts and the mask's save (PUT /api/samples/{stem}/mask). The mask itself is
// a MaskModel (mask_layer.js) sharing the page's undo / redo History.
//
// annotate.js wraps its canvas delegate with `tools.wrap(delegate)`: with the points tool
// every event goes to it as before; with a mask tool the events come here.

import { loadMaskIds } from "./depth.js";
import { MaskModel } from "./mask_layer.js";

export const TOOLS = ["points", "polygon", "brush", "eraser", "segment"];
export const TOOL_KEYS = { v: "points", g: "polygon", d: "brush", e: "eraser", s: "segment" };
const GRAB_PX = 9;
const MAX_FRAME_POINTS = 12;
const PUSH_PX = 12;

const $ = (id) => document.getElementById(id);

function clamp(x, lo, hi) { return Math.max(lo, Math.min(hi, x)); }

function distToSegment(u, v, a, b) {
  const dx = b[0] - a[0], dy = b[1] - a[1];
  const len2 = dx * dx + dy * dy;
  const t = len2 ? clamp(((u - a[0]) * dx + (v - a[1]) * dy) / len2, 0, 1) : 0;
  return { d: Math.hypot(u - (a[0] + t * dx), v - (a[1] + t * dy)), t };
}

export class MaskTools {
  /**
   * ctx: {state (the page's), api, sampleUrl, toast, showError, snapPoint, snapPx,
   * history, hooks: {changed(kind), select(id), info(text)}}.
   */
  constructor(ctx) {
    this.ctx = ctx;
    this.state = ctx.state;
    this.view = null;
    this.model = null;
    this.tool = "points";
    this.brushSize = 8;
    this.draft = null; // polygon being drawn: [[u, v], ...]
    this.selVertex = null; // {id, poly, index}
    this.drag = null;
    this.stroke = null; // {id, bitmap, before, last, value}
    this.prompt = { points: [], labels: [], box: null };
    this.proposal = null; // {polygons, score}
    this.boxDrag = null;
    this.hover = null;
    this.segmentSeq = 0;
    this.lastRedrawMs = 0;
    this._statsTimer = 0;
  }

  attach(view) {
    this.view = view;
    this._wireControls();
    window.addEventListener("keydown", (ev) => this.onKey(ev), { capture: true });
  }

  get editable() { return this.state.editable; }

  get segmentation() { return !!(this.state.meta && this.state.meta.segmentation); }

  // ---------------------------------------------------------------- loading and saving

  /** Load the sample's mask: GET .../mask, plus the id map for instances with holes. */
  async load(detail, idsMap) {
    this.model = new MaskModel(detail.width, detail.height);
    if (this.ctx.history) this.model.useHistory(this.ctx.history);
    const state = await this.ctx.api(this.ctx.sampleUrl(this.state.stem, "/mask"));
    this.model.load(state, idsMap);
    this.model.onChange((kind) => this._changed(kind));
    this._afterChange("load");
  }

  async reload() {
    if (!this.model) return;
    const state = await this.ctx.api(this.ctx.sampleUrl(this.state.stem, "/mask"));
    this.model.load(state, await loadMaskIds(this.state.detail));
    this.draft = null;
    this.selVertex = null;
    this._afterChange("load");
  }

  get dirty() { return !!this.model && this.model.dirty; }

  /** PUT the mask (the caller handles errors; a 409 goes to the conflict dialog). */
  async save() {
    const body = { version: this.state.version, ...(await this.model.requestBody()) };
    const saving = this.model._snapshot();
    const resp = await this.ctx.api(this.ctx.sampleUrl(this.state.stem, "/mask"), { method: "PUT", body });
    this.state.version = resp.version;
    this.model.setSaved(saving, null); // the stored pixels: unknown until reloaded
    this.ctx.hooks.saved?.(resp);
    try { // the stored pixels (the server rasterised the polygons): exact later rasters
      const ids = await loadMaskIds(this.state.detail);
      this.model.setSaved(saving, ids.ids);
      this._afterChange("saved");
    } catch (err) {
      console.warn("could not reload the saved mask", err);
    }
    return resp;
  }

  _changed(kind) {
    if (kind === "undo" || kind === "redo") {
      this.selVertex = null;
      this.ctx.hooks.info?.(kind === "undo" ? "undone" : "redone");
    }
    this._afterChange(kind);
  }

  _afterChange(kind) {
    // the composite (snapping, instance under the cursor, pixel counts) follows soon after
    clearTimeout(this._statsTimer);
    const update = () => {
      if (!this.model) return;
      this.state.mask = this.model.composite();
      this.state.detail.instances = this.model.stats();
      this.ctx.hooks.changed?.(kind);
    };
    if (kind === "load") update();
    else this._statsTimer = setTimeout(update, 60);
    this.renderPanel();
    this.view?.invalidate();
    if (kind !== "load" && kind !== "saved") this.ctx.hooks.edited?.(kind);
  }

  // ---------------------------------------------------------------- tools

  setTool(tool) {
    if (!TOOLS.includes(tool)) return;
    if (tool === "segment" && !this.segmentation) {
      this.ctx.toast("Segmentation is off: start the server with --sam-encoder ENC.onnx "
        + "--sam-decoder DEC.onnx (docs/masks.md).", "info", 6000);
      return;
    }
    if (this.draft && tool !== "polygon") this.draft = null;
    if (tool !== "segment") this.clearPrompt();
    this.tool = tool;
    document.body.dataset.tool = tool;
    for (const b of document.querySelectorAll("#mask-tools [data-tool]")) {
      b.setAttribute("aria-pressed", String(b.dataset.tool === tool));
    }
    $("brush-size-box").hidden = !(tool === "brush" || tool === "eraser");
    $("segment-box").hidden = tool !== "segment";
    this.view?.invalidate();
  }

  setBrushSize(px) {
    this.brushSize = clamp(Math.round(px), 1, 100);
    $("brush-size").value = String(this.brushSize);
    $("brush-size-value").textContent = `${this.brushSize} px`;
    this.view?.invalidate();
  }

  selectedId() { return this.state.selectedId; }

  /** A new, empty instance (in the mask and the points), selected. Returns its id. */
  newInstance() {
    if (!this.editable) return null;
    const id = this.model.nextId(this.state.model.ids);
    if (id === null) { this.ctx.toast("No free instance id (at most 254).", "error"); return null; }
    this.ctx.history.group(() => {
      this.model.addInstance(id, []);
      this.state.model.addInstance(id);
    });
    this.ctx.hooks.select(id);
    return id;
  }

  deleteInstance(id = this.selectedId()) {
    if (!this.editable || id === null || id === undefined) return;
    const n = this.state.model.count(id);
    this.ctx.history.group(() => {
      this.model.removeInstance(id);
      this.state.model.removeInstance(id);
    });
    const next = this.state.model.ids[0];
    this.state.selectedId = next === undefined ? null : next;
    this.ctx.hooks.select(this.state.selectedId);
    this.ctx.hooks.info?.(`deleted instance ${id}${n ? ` and its ${n} point(s)` : ""} (Ctrl+Z undoes)`);
  }

  /** The instance a new shape goes to: the selected one when it has no glass yet (or
   * `add`), else a new one. */
  _targetFor(add) {
    const sel = this.selectedId();
    if (sel !== null && (add || this.model.isEmpty(sel))) {
      if (!this.model.has(sel)) return { id: sel, create: true };
      return { id: sel, create: false };
    }
    const id = this.model.nextId(this.state.model.ids);
    return id === null ? null : { id, create: true };
  }

  _addShape(polygons, { add = false } = {}) {
    const target = this._targetFor(add);
    if (!target) { this.ctx.toast("No free instance id (at most 254).", "error"); return null; }
    this.ctx.history.group(() => {
      if (target.create) this.model.addInstance(target.id, []);
      for (const p of polygons) this.model.addPolygon(target.id, p);
      this.state.model.addInstance(target.id);
    });
    this.ctx.hooks.select(target.id);
    return target.id;
  }

  closeDraft(ev = null) {
    if (!this.draft || this.draft.length < 3) return false;
    const poly = this.draft.map((p) => [p[0], p[1]]);
    this.draft = null;
    const id = this._addShape([poly], { add: !!(ev && ev.shiftKey) });
    if (id !== null) this.ctx.hooks.info?.(`polygon closed: instance ${id} (F: use its outline as frame points)`);
    this.view.invalidate();
    return true;
  }

  /** The selected polygon instance's outline, pushed outward onto valid frame depth, as
   * its clicked frame points (one undo step). */
  outlineToPoints(id = this.selectedId()) {
    const e = id !== null ? this.model.get(id) : null;
    if (!this.editable || !e || e.kind !== "poly" || !e.polygons.length) {
      this.ctx.toast("Select an instance drawn with the polygon tool first.", "info", 4000);
      return 0;
    }
    const poly = e.polygons.reduce((a, b) => (b.length > a.length ? b : a));
    const step = Math.max(1, Math.ceil(poly.length / MAX_FRAME_POINTS));
    const cu = poly.reduce((s, p) => s + p[0], 0) / poly.length;
    const cv = poly.reduce((s, p) => s + p[1], 0) / poly.length;
    const mask = this.model.composite();
    const depth = this.state.depth;
    const w = this.model.width, h = this.model.height;
    const ok = (u, v) => u >= 0 && v >= 0 && u < w && v < h && mask.ids[v * w + u] === 0
      && (!depth || depth.valid(u, v));
    const points = [];
    for (let i = 0; i < poly.length; i += step) {
      const [pu, pv] = poly[i];
      const len = Math.hypot(pu - cu, pv - cv) || 1;
      const du = (pu - cu) / len, dv = (pv - cv) / len;
      let found = null;
      for (let t = 0; t <= PUSH_PX && !found; t += 0.5) {
        const u = Math.round(pu + du * t), v = Math.round(pv + dv * t);
        if (ok(u, v)) found = [u, v];
      }
      if (!found && depth) {
        const s = this.ctx.snapPoint(clamp(Math.round(pu), 0, w - 1), clamp(Math.round(pv), 0, h - 1),
          depth, mask, this.ctx.snapPx);
        if (s) found = [s.u, s.v];
      }
      if (found && !points.some((p) => p[0] === found[0] && p[1] === found[1])) points.push(found);
    }
    if (!points.length) {
      this.ctx.toast("No valid frame depth next to this outline.", "info", 4000);
      return 0;
    }
    this.ctx.history.group(() => {
      this.state.model.addInstance(id);
      this.state.model.edit((pts) => { pts.get(id).push(...points); });
    });
    this.ctx.hooks.select(id);
    this.ctx.hooks.info?.(`${points.length} frame point(s) from the outline of instance ${id}`);
    return points.length;
  }

  // ---------------------------------------------------------------- segment

  clearPrompt() {
    this.prompt = { points: [], labels: [], box: null };
    this.proposal = null;
    this.segmentSeq += 1;
    this._renderSegment();
    this.view?.invalidate();
  }

  async _requestProposal() {
    const seq = ++this.segmentSeq;
    const body = { points: this.prompt.points, labels: this.prompt.labels, box: this.prompt.box };
    $("segment-state").textContent = "segmenting…";
    try {
      const resp = await this.ctx.api(this.ctx.sampleUrl(this.state.stem, "/segment"), { method: "POST", body });
      if (seq !== this.segmentSeq) return;
      this.proposal = resp.polygons.length ? resp : null;
      if (!this.proposal) this.ctx.toast("The model found nothing there.", "info", 3000);
    } catch (err) {
      if (seq === this.segmentSeq) this.ctx.showError(err);
    }
    if (seq === this.segmentSeq) { this._renderSegment(); this.view.invalidate(); }
  }

  _promptClick(u, v, label) {
    if (this.prompt.points.length >= 64) return;
    this.prompt.points.push([Math.round(u), Math.round(v)]);
    this.prompt.labels.push(label);
    this._requestProposal();
  }

  keepProposal() {
    if (!this.proposal || !this.editable) return false;
    const polys = this.proposal.polygons.map((p) => p.map((q) => [q[0], q[1]]));
    const id = this._addShape(polys);
    this.clearPrompt();
    if (id !== null) this.ctx.hooks.info?.(`segment kept as instance ${id}`);
    return true;
  }

  _renderSegment() {
    const el = $("segment-state");
    if (!el) return;
    const n = this.prompt.points.length;
    el.textContent = this.proposal
      ? `proposal: score ${this.proposal.score.toFixed(2)}, ${this.proposal.pixels.toLocaleString()} px`
      : n || this.prompt.box ? "no proposal" : "click the pane (Shift: not glass), or drag a box";
    $("segment-keep").disabled = !this.proposal || !this.editable;
    $("segment-clear").disabled = !n && !this.prompt.box;
  }

  // ---------------------------------------------------------------- canvas events

  wrap(base) {
    const t = this;
    const mine = () => t.tool !== "points" && t.model;
    return {
      drawImage(ctx, view) {
        base.drawImage?.(ctx, view);
        t.drawImage(ctx, view);
      },
      draw(ctx, view) {
        base.draw?.(ctx, view);
        t.drawScreen(ctx, view);
      },
      hit(u, v, x, y) { return mine() ? t.hit(u, v, x, y) : base.hit?.(u, v, x, y) ?? null; },
      dragStart(h, ev) { return h && h.mask ? t.dragStart(h, ev) : base.dragStart?.(h, ev); },
      drag(h, u, v, ev) { return h && h.mask ? t.dragMove(h, u, v, ev) : base.drag?.(h, u, v, ev); },
      dragEnd(h, u, v, ev, info) { return h && h.mask ? t.dragEnd(h, u, v, ev, info) : base.dragEnd?.(h, u, v, ev, info); },
      click(u, v, ev) { return mine() ? t.click(u, v, ev) : base.click?.(u, v, ev); },
      contextMenu(u, v, h, ev) { return mine() ? t.contextMenu(u, v, h, ev) : base.contextMenu?.(u, v, h, ev); },
      hover(u, v, x, y) { t.hover = u === null ? null : { u, v }; base.hover?.(u, v, x, y); },
      viewChanged(v) { base.viewChanged?.(v); },
    };
  }

  _inImage(u, v) {
    return u >= -0.5 && v >= -0.5 && u <= this.model.width - 0.5 && v <= this.model.height - 0.5;
  }

  _clampPoint(u, v) {
    return [clamp(Math.round(u * 2) / 2, -0.5, this.model.width - 0.5),
            clamp(Math.round(v * 2) / 2, -0.5, this.model.height - 0.5)];
  }

  hit(u, v) {
    if (!this.editable && this.tool !== "segment") return null;
    const grab = GRAB_PX / this.view.scale;
    if (this.tool === "polygon") {
      if (this.draft) {
        const f = this.draft[0];
        if (this.draft.length >= 3 && Math.hypot(f[0] - u, f[1] - v) <= grab) return { mask: "close" };
        return null;
      }
      const id = this.selectedId();
      const e = id !== null ? this.model.get(id) : null;
      if (!e || e.kind !== "poly") return null;
      let best = null;
      e.polygons.forEach((poly, pi) => poly.forEach((p, i) => {
        const d = Math.hypot(p[0] - u, p[1] - v);
        if (d <= grab && (!best || d < best.d)) best = { mask: "vertex", id, poly: pi, index: i, d };
      }));
      if (best) return best;
      e.polygons.forEach((poly, pi) => poly.forEach((p, i) => {
        const q = poly[(i + 1) % poly.length];
        const { d } = distToSegment(u, v, p, q);
        if (d <= grab * 0.7 && (!best || d < best.d)) best = { mask: "edge", id, poly: pi, index: i, d, u, v };
      }));
      return best;
    }
    if (this.tool === "brush" || this.tool === "eraser") {
      return this._inImage(u, v) ? { mask: "paint", u, v } : null;
    }
    if (this.tool === "segment") return this._inImage(u, v) ? { mask: "box", u, v } : null;
    return null;
  }

  dragStart(h, ev) {
    if (h.mask === "close") return;
    if (h.mask === "vertex" || h.mask === "edge") {
      const before = this.model._snapshot();
      let index = h.index;
      if (h.mask === "edge") { // insert a vertex on the edge, then drag it
        const e = this.model.get(h.id);
        const verts = e.polygons[h.poly].slice();
        index = h.index + 1;
        verts.splice(index, 0, this._clampPoint(h.u, h.v));
        this.model.setPolygonLive(h.id, h.poly, verts);
      } else if (ev.altKey) { // Alt-click removes the vertex
        this.model.removeVertex(h.id, h.poly, h.index);
        this.selVertex = null;
        this.drag = { done: true };
        return;
      }
      this.selVertex = { id: h.id, poly: h.poly, index };
      this.drag = { kind: "vertex", before, id: h.id, poly: h.poly, index, inserted: h.mask === "edge" };
      this.view.invalidate();
      return;
    }
    if (h.mask === "paint") this._strokeStart(h, ev);
    if (h.mask === "box") this.boxDrag = { u0: h.u, v0: h.v, u1: h.u, v1: h.v };
  }

  dragMove(h, u, v) {
    if (this.drag && this.drag.kind === "vertex") {
      const t0 = performance.now();
      const e = this.model.get(this.drag.id);
      const verts = e.polygons[this.drag.poly].slice();
      verts[this.drag.index] = this._clampPoint(u, v);
      this.model.setPolygonLive(this.drag.id, this.drag.poly, verts);
      this.view.render(); // redraw now: the drag follows the pointer within the frame
      this.lastRedrawMs = performance.now() - t0;
      return;
    }
    if (this.stroke) { this._strokeTo(u, v); return; }
    if (this.boxDrag) { this.boxDrag.u1 = u; this.boxDrag.v1 = v; this.view.invalidate(); }
  }

  dragEnd(h, u, v, ev, { moved, cancelled }) {
    if (h.mask === "close") { if (!cancelled) this.closeDraft(ev); return; }
    if (this.drag && this.drag.done) { this.drag = null; return; }
    if (this.drag && this.drag.kind === "vertex") {
      const d = this.drag;
      this.drag = null;
      if (cancelled) { this.model._restore(d.before, "edit"); return; }
      if (moved || d.inserted) this.model.commitLive(d.before);
      else this.view.invalidate(); // a plain click selected the vertex
      return;
    }
    if (this.stroke) { this._strokeEnd(cancelled); return; }
    if (this.boxDrag) {
      const b = this.boxDrag;
      this.boxDrag = null;
      if (cancelled) return;
      if (!moved) { this._promptClick(b.u0, b.v0, ev.shiftKey ? 0 : 1); return; }
      const [u0, v0] = this._clampPoint(Math.min(b.u0, u), Math.min(b.v0, v));
      const [u1, v1] = this._clampPoint(Math.max(b.u0, u), Math.max(b.v0, v));
      if (u1 - u0 < 1 || v1 - v0 < 1) return;
      this.prompt.box = [u0, v0, u1, v1];
      this._requestProposal();
    }
  }

  click(u, v, ev) {
    if (!this._inImage(u, v)) return;
    if (this.tool === "polygon") {
      if (!this.editable) return;
      this.selVertex = null;
      const p = this._clampPoint(u, v);
      if (this.draft) this.draft.push(p); else this.draft = [p];
      this.ctx.hooks.info?.(`polygon: ${this.draft.length} vertices (Enter closes, Esc cancels)`);
      this.view.invalidate();
    }
    void ev;
  }

  contextMenu(u, v, _h, ev) {
    if (this.tool === "segment" && this._inImage(u, v)) { this._promptClick(u, v, 0); return; }
    if (this.tool === "polygon" && this.draft) { this.draft.pop(); if (!this.draft.length) this.draft = null; this.view.invalidate(); }
    void ev;
  }

  // brush / eraser strokes

  _strokeStart(h, ev) {
    let id = this.selectedId();
    const value = this.tool === "brush" ? 1 : 0;
    if (value === 0 && (id === null || !this.model.has(id))) {
      this.ctx.toast("Select the instance to erase from first.", "info", 3000);
      return;
    }
    let created = false;
    if (id === null || (!this.model.has(id) && value)) {
      created = id === null;
      if (created) id = this.model.nextId(this.state.model.ids);
      if (id === null) return;
    }
    const before = this.model._snapshot();
    const bitmap = this.model.rasterCopy(id);
    this.stroke = { id, bitmap, before, last: [h.u, h.v], value, created };
    const box = this.model.paint(bitmap, h.u, h.v, this.brushSize / 2, value);
    this.model.refreshRaster(id, bitmap, [0, 0, this.model.width, this.model.height]);
    void box;
    void ev;
    this.view.invalidate();
  }

  _strokeTo(u, v) {
    const s = this.stroke;
    const box = this.model.paint(s.bitmap, u, v, this.brushSize / 2, s.value, s.last[0], s.last[1]);
    s.last = [u, v];
    this.model.refreshRaster(s.id, s.bitmap, box);
    this.view.invalidate();
  }

  _strokeEnd(cancelled) {
    const s = this.stroke;
    this.stroke = null;
    if (cancelled) { this.view.invalidate(); return; }
    const stored = { id: s.id, kind: "raster", polygons: [], bitmap: s.bitmap };
    this.ctx.history.group(() => {
      this.model.edit((m) => { m.set(s.id, stored); });
      this.state.model.addInstance(s.id);
    });
    if (s.id !== this.selectedId()) this.ctx.hooks.select(s.id);
  }

  // ---------------------------------------------------------------- drawing

  drawImage(ctx, view) {
    if (!this.model) return;
    const live = this.stroke ? { id: this.stroke.id } : null;
    this.model.draw(ctx, { opacity: this.state.opacity, selectedId: this.selectedId(), scale: view.scale, live });
    ctx.globalAlpha = 1;
    if (this.proposal) {
      const p = new Path2D();
      for (const poly of this.proposal.polygons) {
        poly.forEach((q, i) => (i ? p.lineTo(q[0] + 0.5, q[1] + 0.5) : p.moveTo(q[0] + 0.5, q[1] + 0.5)));
        p.closePath();
      }
      ctx.globalAlpha = 0.35;
      ctx.fillStyle = "#4dd2ff";
      ctx.fill(p);
      ctx.globalAlpha = 1;
      ctx.setLineDash([4 / view.scale, 3 / view.scale]);
      ctx.lineWidth = 2 / view.scale;
      ctx.strokeStyle = "#4dd2ff";
      ctx.stroke(p);
      ctx.setLineDash([]);
    }
  }

  drawScreen(ctx, view) {
    if (!this.model) return;
    const sel = this.selectedId();
    const e = sel !== null ? this.model.get(sel) : null;
    if (this.tool === "polygon" && e && e.kind === "poly") {
      e.polygons.forEach((poly, pi) => poly.forEach((p, i) => {
        const s = view.toScreen(p[0], p[1]);
        const isSel = this.selVertex && this.selVertex.id === sel && this.selVertex.poly === pi
          && this.selVertex.index === i;
        ctx.fillStyle = isSel ? "#ffffff" : "#111111";
        ctx.strokeStyle = isSel ? "#111111" : "#ffffff";
        ctx.lineWidth = 1.5;
        ctx.fillRect(s.x - 4, s.y - 4, 8, 8);
        ctx.strokeRect(s.x - 4, s.y - 4, 8, 8);
      }));
    }
    if (this.draft) {
      ctx.save();
      ctx.strokeStyle = "#ffe14d";
      ctx.lineWidth = 2;
      ctx.beginPath();
      this.draft.forEach((p, i) => {
        const s = view.toScreen(p[0], p[1]);
        if (i) ctx.lineTo(s.x, s.y); else ctx.moveTo(s.x, s.y);
      });
      if (this.hover) { const s = view.toScreen(this.hover.u, this.hover.v); ctx.lineTo(s.x, s.y); }
      ctx.stroke();
      this.draft.forEach((p, i) => {
        const s = view.toScreen(p[0], p[1]);
        ctx.fillStyle = i === 0 ? "#ffe14d" : "#ffffff";
        ctx.fillRect(s.x - 3.5, s.y - 3.5, 7, 7);
      });
      ctx.restore();
    }
    if ((this.tool === "brush" || this.tool === "eraser") && this.hover) {
      const s = view.toScreen(this.hover.u, this.hover.v);
      ctx.beginPath();
      ctx.arc(s.x, s.y, Math.max(2, (this.brushSize / 2) * view.scale), 0, 2 * Math.PI);
      ctx.strokeStyle = this.tool === "brush" ? "#ffffff" : "#ff6b6b";
      ctx.lineWidth = 1.5;
      ctx.stroke();
    }
    if (this.tool === "segment") {
      this.prompt.points.forEach((p, i) => {
        const s = view.toScreen(p[0], p[1]);
        ctx.beginPath();
        ctx.arc(s.x, s.y, 5, 0, 2 * Math.PI);
        ctx.fillStyle = this.prompt.labels[i] ? "#3ddc84" : "#ff3b3b";
        ctx.fill();
        ctx.strokeStyle = "#000";
        ctx.stroke();
      });
      const b = this.boxDrag ? [this.boxDrag.u0, this.boxDrag.v0, this.boxDrag.u1, this.boxDrag.v1] : this.prompt.box;
      if (b) {
        const a = view.toScreen(b[0], b[1]), c = view.toScreen(b[2], b[3]);
        ctx.setLineDash([5, 4]);
        ctx.strokeStyle = "#4dd2ff";
        ctx.lineWidth = 1.5;
        ctx.strokeRect(a.x, a.y, c.x - a.x, c.y - a.y);
        ctx.setLineDash([]);
      }
    }
  }

  // ---------------------------------------------------------------- panel and keys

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

  _wireControls() {
    for (const b of document.querySelectorAll("#mask-tools [data-tool]")) {
      b.addEventListener("click", () => this.setTool(b.dataset.tool));
    }
    $("brush-size").addEventListener("input", (ev) => this.setBrushSize(Number(ev.target.value)));
    $("new-instance").addEventListener("click", () => this.newInstance());
    $("delete-instance").addEventListener("click", () => this.deleteInstance());
    $("outline-points").addEventListener("click", () => this.outlineToPoints());
    $("segment-keep").addEventListener("click", () => this.keepProposal());
    $("segment-clear").addEventListener("click", () => this.clearPrompt());
    const seg = document.querySelector("#mask-tools [data-tool='segment']");
    if (seg && !this.segmentation) {
      seg.title = "Segment (S): off on this server; start it with --sam-encoder and --sam-decoder";
      seg.classList.add("unavailable");
    }
    this.setBrushSize(this.brushSize);
    this.setTool("points");
  }

  /** Window keydown (capture): the mask tools' keys; others go on to annotate.js. */
  onKey(ev) {
    if (!this.model || $("conflict-dialog").open || $("help-dialog").open) return;
    const t = ev.target;
    if (t instanceof HTMLElement && (t.tagName === "INPUT" || t.tagName === "TEXTAREA"
        || t.tagName === "SELECT" || t.isContentEditable)) return;
    if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
    const key = ev.key;
    const done = () => { ev.preventDefault(); ev.stopImmediatePropagation(); };
    const lower = key.length === 1 ? key.toLowerCase() : key;
    if (TOOL_KEYS[lower] && !ev.shiftKey) { this.setTool(TOOL_KEYS[lower]); done(); return; }
    if (lower === "i") { this.newInstance(); done(); return; }
    if (lower === "f") { this.outlineToPoints(); done(); return; }
    if (key === "," || key === ".") {
      if (this.tool === "brush" || this.tool === "eraser") {
        this.setBrushSize(this.brushSize + (key === "." ? 2 : -2));
        done();
      }
      return;
    }
    if (key === "Delete" && ev.shiftKey) { this.deleteInstance(); done(); return; }
    if (this.tool === "polygon") {
      if (this.draft) {
        if (key === "Enter") { this.closeDraft(ev); done(); return; }
        if (key === "Escape") { this.draft = null; this.view.invalidate(); done(); return; }
        if (key === "Backspace") { this.draft.pop(); if (!this.draft.length) this.draft = null; this.view.invalidate(); done(); return; }
      } else if (this.selVertex && (key === "Delete" || key === "Backspace")) {
        const sv = this.selVertex;
        this.selVertex = null;
        this.model.removeVertex(sv.id, sv.poly, sv.index);
        done();
        return;
      }
    }
    if (this.tool === "segment") {
      if ((key === "Enter" || lower === "k") && this.proposal) { this.keepProposal(); done(); return; }
      if (key === "Escape" && (this.proposal || this.prompt.points.length || this.prompt.box)) {
        this.clearPrompt(); done();
      }
    }
  }
}
