// Brush tool (D): paint glass into the selected instance (a new one when none is
// selected); the eraser (tools/eraser.js) is the same stroke with value 0. , and . change
// the diameter (shared by both, shown in the tool bar's Size panel while either is active).

import { clamp } from "../mask_tools.js";
import { inImage } from "./polygon.js";

const $ = (id) => document.getElementById(id);

/** The brush diameter (image pixels), shared by the brush and the eraser. */
export const brushSize = {
  px: 8,
  set(px, view) {
    this.px = clamp(Math.round(px), 1, 100);
    const input = $("brush-size");
    if (input) input.value = String(this.px);
    const out = $("brush-size-value");
    if (out) out.textContent = `${this.px} px`;
    view?.invalidate();
  },
};

/** A stroke tool painting `value` (1: glass, 0: erase). ctx: {store, masks, view, toast}. */
export function strokeTool(ctx, { value, ...spec }) {
  const { masks } = ctx;
  const model = () => masks.model;
  const t = {
    edits: true, cursor: "none", panel: "brush-size-box",
    ...spec,
    stroke: null, // {id, bitmap, before, last, value}
    hoverAt: null,

    deactivate() { t.stroke = null; masks.live = null; },

    hit(u, v) {
      if (!ctx.store.editable || !model()) return null;
      return inImage(u, v, model().width, model().height) ? { kind: "paint", u, v } : null;
    },

    down(h) {
      const m = model();
      let id = ctx.store.selectedId;
      if (value === 0 && (id === null || !m.has(id))) {
        ctx.toast("Select the instance to erase from first.", "info", 3000);
        return;
      }
      if (id === null) id = m.nextId(ctx.store.model.ids);
      if (id === null) return;
      const before = m._snapshot();
      const bitmap = m.rasterCopy(id);
      t.stroke = { id, bitmap, before, last: [h.u, h.v] };
      masks.live = { id };
      m.paint(bitmap, h.u, h.v, brushSize.px / 2, value);
      m.refreshRaster(id, bitmap, [0, 0, m.width, m.height]);
      ctx.view.invalidate();
    },

    drag(_h, u, v) {
      const s = t.stroke;
      if (!s) return;
      const box = model().paint(s.bitmap, u, v, brushSize.px / 2, value, s.last[0], s.last[1]);
      s.last = [u, v];
      model().refreshRaster(s.id, s.bitmap, box);
      ctx.view.invalidate();
    },

    up(_h, _u, _v, _ev, { cancelled }) {
      const s = t.stroke;
      t.stroke = null;
      masks.live = null;
      if (!s) return;
      if (cancelled) { ctx.view.invalidate(); return; }
      masks.setRaster(s.id, s.bitmap);
    },

    hover(u, v) { t.hoverAt = u === null ? null : { u, v }; },

    draw(c, view) {
      if (!t.hoverAt) return;
      const s = view.toScreen(t.hoverAt.u, t.hoverAt.v);
      c.beginPath();
      c.arc(s.x, s.y, Math.max(2, (brushSize.px / 2) * view.scale), 0, 2 * Math.PI);
      c.strokeStyle = value ? "#ffffff" : "#ff6b6b";
      c.lineWidth = 1.5;
      c.stroke();
    },

    onKey(ev) {
      if (ev.ctrlKey || ev.metaKey || ev.altKey) return false;
      if (ev.key === "," || ev.key === ".") {
        brushSize.set(brushSize.px + (ev.key === "." ? 2 : -2), ctx.view);
        return true;
      }
      return false;
    },
  };
  return t;
}

export function brushTool(ctx) {
  return strokeTool(ctx, {
    value: 1, name: "brush", key: "d", label: "✎ Brush",
    title: "Brush (D): paint glass into the selected instance (a new one when none is selected)",
    help: [["Brush / eraser: drag; , / .", "paint / erase the selected instance; smaller / larger"]],
  });
}

/** The Size slider of the brush and eraser (once for both). */
export function wireBrushSize(view) {
  $("brush-size").addEventListener("input", (ev) => brushSize.set(Number(ev.target.value), view));
  brushSize.set(brushSize.px, view);
}
