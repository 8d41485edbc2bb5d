// Segment tool (S): Segment Anything proposals (POST /api/samples/{stem}/segment). Click
// the pane (Shift-click or right-click: not glass) or drag a box; Enter (K) keeps the
// proposal as an instance, Esc discards it. Off when the server has no SAM models.

import { inImage } from "./polygon.js";
import { clamp } from "../mask_tools.js";

const $ = (id) => document.getElementById(id);

/** ctx: {store, masks, view, api, sampleUrl, toast, showError, info}. */
export function segmentTool(ctx) {
  const { masks } = ctx;
  const model = () => masks.model;
  const clampBox = (u, v) => [clamp(Math.round(u * 2) / 2, -0.5, model().width - 0.5),
                              clamp(Math.round(v * 2) / 2, -0.5, model().height - 0.5)];
  const t = {
    name: "segment", key: "s", label: "✦ Segment", cursor: "crosshair", panel: "segment-box", edits: true,
    title: "Segment (S): click the pane (Shift-click or right-click: not glass) or drag a box; "
      + "Enter keeps the proposal",
    help: [["Segment: click, Shift-click or right-click, drag", "glass here, not glass here, a box "
      + "around the pane; Enter (K) keeps the proposal, Esc discards it"]],
    prompt: { points: [], labels: [], box: null },
    proposal: null, // {polygons, score, pixels}
    boxDrag: null,
    seq: 0,

    unavailable() {
      return masks.segmentation ? ""
        : "Segmentation is off: start the server with --sam-encoder ENC.onnx --sam-decoder DEC.onnx (docs/masks.md).";
    },

    activate() { t.render(); },
    deactivate() { t.clear(); },

    clear() {
      t.prompt = { points: [], labels: [], box: null };
      t.proposal = null;
      t.seq += 1;
      t.render();
      ctx.view?.invalidate();
    },

    async request() {
      const seq = ++t.seq;
      const body = { points: t.prompt.points, labels: t.prompt.labels, box: t.prompt.box };
      $("segment-state").textContent = "segmenting…";
      try {
        const resp = await ctx.api(ctx.sampleUrl(ctx.store.stem, "/segment"), { method: "POST", body });
        if (seq !== t.seq) return;
        t.proposal = resp.polygons.length ? resp : null;
        if (!t.proposal) ctx.toast("The model found nothing there.", "info", 3000);
      } catch (err) {
        if (seq === t.seq) ctx.showError(err);
      }
      if (seq === t.seq) { t.render(); ctx.view.invalidate(); }
    },

    promptClick(u, v, label) {
      if (t.prompt.points.length >= 64) return;
      t.prompt.points.push([clamp(Math.round(u), 0, model().width - 1), clamp(Math.round(v), 0, model().height - 1)]);
      t.prompt.labels.push(label);
      t.request();
    },

    keep() {
      if (!t.proposal || !ctx.store.editable) return false;
      const polys = t.proposal.polygons.map((p) => p.map((q) => [q[0], q[1]]));
      const id = masks.addShape(polys);
      t.clear();
      if (id !== null) ctx.info(`segment kept as instance ${id}`);
      return true;
    },

    render() {
      const el = $("segment-state");
      if (!el) return;
      const n = t.prompt.points.length;
      el.textContent = t.proposal
        ? `proposal: score ${t.proposal.score.toFixed(2)}, ${t.proposal.pixels.toLocaleString()} px`
        : n || t.prompt.box ? "no proposal" : "click the pane (Shift: not glass), or drag a box";
      $("segment-keep").disabled = !t.proposal || !ctx.store.editable;
      $("segment-clear").disabled = !n && !t.prompt.box;
    },

    hit(u, v) {
      if (!model()) return null;
      return inImage(u, v, model().width, model().height) ? { kind: "box", u, v } : null;
    },

    down(h) { t.boxDrag = { u0: h.u, v0: h.v, u1: h.u, v1: h.v }; },

    drag(_h, u, v) {
      if (!t.boxDrag) return;
      t.boxDrag.u1 = u; t.boxDrag.v1 = v;
      ctx.view.invalidate();
    },

    up(_h, u, v, ev, { moved, cancelled }) {
      const b = t.boxDrag;
      t.boxDrag = null;
      if (!b || cancelled) return;
      if (!moved) { t.promptClick(b.u0, b.v0, ev.shiftKey ? 0 : 1); return; }
      const [u0, v0] = clampBox(Math.min(b.u0, u), Math.min(b.v0, v));
      const [u1, v1] = clampBox(Math.max(b.u0, u), Math.max(b.v0, v));
      if (u1 - u0 < 1 || v1 - v0 < 1) return;
      t.prompt.box = [u0, v0, u1, v1];
      t.request();
    },

    contextMenu(u, v) {
      if (model() && inImage(u, v, model().width, model().height)) t.promptClick(u, v, 0);
    },

    drawImage(c, view) {
      if (!t.proposal) return;
      const p = new Path2D();
      for (const poly of t.proposal.polygons) {
        poly.forEach((q, i) => (i ? p.lineTo(q[0] + 0.5, q[1] + 0.5) : p.moveTo(q[0] + 0.5, q[1] + 0.5)));
        p.closePath();
      }
      c.globalAlpha = 0.35;
      c.fillStyle = "#4dd2ff";
      c.fill(p);
      c.globalAlpha = 1;
      c.setLineDash([4 / view.scale, 3 / view.scale]);
      c.lineWidth = 2 / view.scale;
      c.strokeStyle = "#4dd2ff";
      c.stroke(p);
      c.setLineDash([]);
    },

    draw(c, view) {
      t.prompt.points.forEach((p, i) => {
        const s = view.toScreen(p[0], p[1]);
        c.beginPath();
        c.arc(s.x, s.y, 5, 0, 2 * Math.PI);
        c.fillStyle = t.prompt.labels[i] ? "#3ddc84" : "#ff3b3b";
        c.fill();
        c.strokeStyle = "#000";
        c.stroke();
      });
      const bd = t.boxDrag;
      const b = bd ? [bd.u0, bd.v0, bd.u1, bd.v1] : t.prompt.box;
      if (b) {
        const a = view.toScreen(b[0], b[1]), d = view.toScreen(b[2], b[3]);
        c.setLineDash([5, 4]);
        c.strokeStyle = "#4dd2ff";
        c.lineWidth = 1.5;
        c.strokeRect(a.x, a.y, d.x - a.x, d.y - a.y);
        c.setLineDash([]);
      }
    },

    onKey(ev) {
      if (ev.ctrlKey || ev.metaKey || ev.altKey) return false;
      const lower = ev.key.length === 1 ? ev.key.toLowerCase() : ev.key;
      if ((ev.key === "Enter" || lower === "k") && t.proposal) { t.keep(); return true; }
      if (ev.key === "Escape" && (t.proposal || t.prompt.points.length || t.prompt.box)) { t.clear(); return true; }
      return false;
    },

    wire() {
      $("segment-keep").addEventListener("click", () => t.keep());
      $("segment-clear").addEventListener("click", () => t.clear());
    },
  };
  return t;
}
