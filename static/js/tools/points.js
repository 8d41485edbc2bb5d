// Points tool (V): click frame points of the selected pane (snapped to valid sensor depth
// outside the glass; a click next to another pane selects it first), drag one to move it,
// right-click one to delete it. The points layer (every pane's points, the worst residual,
// the snap flash) is drawn whatever the tool: `drawLayer`.

import { cssColor } from "../colors.js";
import { instancesNear, snapPoint } from "../depth.js";
import { pointClass, RESIDUAL_COLORS, worstPoint } from "../fit_feedback.js";
import { clamp } from "../mask_tools.js";

/** Clicks snap to valid depth outside the glass within this many image pixels. */
export const SNAP_PX = 4;
/** A click within this many image pixels of an instance selects it. */
export const RING_PX = 20;
/** Points are grabbed within this many screen pixels. */
const GRAB_PX = 9;
const POINT_RADIUS_PX = 5;

export function label(ctx, text, x, y, color) {
  ctx.save();
  ctx.font = "600 12px system-ui, sans-serif";
  ctx.textBaseline = "middle";
  const w = ctx.measureText(text).width;
  ctx.fillStyle = "rgba(0,0,0,0.75)";
  ctx.fillRect(x - 3, y - 9, w + 6, 18);
  ctx.fillStyle = color;
  ctx.fillText(text, x, y);
  ctx.restore();
}

/**
 * ctx: {store, view (getter), select(id, {point}), info(text), toast, refused(), focusView(),
 * showCursor(u, v)}. The store holds model (AnnotationModel), selectedId, selectedPoint,
 * fits, depth, mask, detail, editable, snap.
 */
export function pointsTool(ctx) {
  const { store } = ctx;
  const size = () => [store.detail.width, store.detail.height];
  const t = {
    name: "points", key: "v", label: "● Points", cursor: "crosshair", edits: false,
    title: "Points (V): click frame points of the selected pane",
    help: [
      ["Click", "add a point to the selected instance (snapped to valid depth outside the glass; "
        + "a click near another instance selects it first)"],
      ["Drag a point", "move it"],
      ["Right-click a point", "delete it"],
    ],
    dragging: null, // {id, index, u, v}
    flash: null, // {from, to, until}
    hoverAt: null, // {u, v, snap}

    /** Where a click at pixel (u, v) puts a point (snapping), or null (refused, explained). */
    place(u, v) {
      if (!store.snap || !store.depth || !store.mask) { ctx.info(""); return { u, v }; }
      const snap = snapPoint(u, v, store.depth, store.mask, SNAP_PX);
      if (!snap) {
        const glass = store.mask.ids[v * store.mask.width + u];
        if (glass) {
          ctx.info(`not added: inside glass ${glass}, no valid depth within ${SNAP_PX} px`);
          ctx.toast(`That pixel is inside glass instance ${glass}: click on its frame, outside the glass.`,
                    "info", 4000);
          ctx.refused(); // not an edit: Ctrl+Z must not undo a real one
          ctx.focusView(); // the message never takes the keys
          return null;
        }
        ctx.info(`no valid sensor depth within ${SNAP_PX} px: point kept where clicked`);
        return { u, v };
      }
      if (snap.distance > 0) {
        ctx.info(`snapped ${snap.distance.toFixed(1)} px to (${snap.u}, ${snap.v})`);
        t.flash = { from: [u, v], to: [snap.u, snap.v], until: performance.now() + 1200 };
      } else {
        ctx.info("");
      }
      return { u: snap.u, v: snap.v };
    },

    hit(u, v) {
      if (!store.editable || !store.model) return null;
      return store.model.nearest(u, v, GRAB_PX / ctx.view.scale);
    },

    down(h) {
      ctx.select(h.id, { point: h.index });
      const p = store.model.get(h.id)[h.index];
      t.dragging = { id: h.id, index: h.index, u: p[0], v: p[1] };
    },

    drag(_h, u, v) {
      const [w, hh] = size();
      t.dragging.u = clamp(Math.round(u), 0, w - 1);
      t.dragging.v = clamp(Math.round(v), 0, hh - 1);
      t.show(t.dragging.u, t.dragging.v);
      ctx.view.invalidate();
    },

    up(h, _u, _v, _ev, { moved, cancelled }) {
      const d = t.dragging;
      t.dragging = null;
      if (!moved || cancelled || !d) { ctx.view.invalidate(); return; }
      const target = t.place(d.u, d.v);
      if (target) store.model.movePoint(h.id, h.index, target.u, target.v);
      ctx.view.invalidate();
    },

    click(u, v) {
      if (!store.model) return;
      const [w, h] = size();
      if (u < -0.5 || v < -0.5 || u > w - 0.5 || v > h - 0.5) return; // (the view clamps near misses)
      const pu = clamp(Math.round(u), 0, w - 1), pv = clamp(Math.round(v), 0, h - 1);
      const near = store.mask ? instancesNear(pu, pv, store.mask, RING_PX) : [];
      if (near.length && !near.some((c) => c.id === store.selectedId)) ctx.select(near[0].id);
      if (!store.editable) return; // read-only: a click selects, it is not an edit (the banner says why)
      if (store.selectedId === null) {
        ctx.toast("Select a glass instance first (keys 1–9), or click next to one.", "info", 4000);
        return;
      }
      const target = t.place(pu, pv);
      if (!target) return;
      const id = store.selectedId;
      const index = store.model.addPoint(id, target.u, target.v);
      store.set({ selectedPoint: { id, index } });
    },

    contextMenu(_u, _v, h) {
      if (!store.editable || !h || h.index === undefined) return;
      store.model.removePoint(h.id, h.index);
      store.set({ selectedPoint: null });
      ctx.info(`deleted point ${h.index + 1} of instance ${h.id}`);
    },

    hover(u, v) {
      if (t.dragging) { t.show(t.dragging.u, t.dragging.v); return; } // the point, not the pointer
      if (u === null) { t.hoverAt = null; return; }
      t.show(u, v);
    },

    show(u, v) {
      const snap = store.depth && store.mask && store.snap ? snapPoint(u, v, store.depth, store.mask, SNAP_PX) : null;
      t.hoverAt = { u, v, snap };
      if (t.dragging) ctx.showCursor(u, v); // the page's layer showed the pointer's pixel
    },

    /** The snap preview under the cursor (screen space; this tool only). */
    draw(c, view) {
      const h = t.hoverAt;
      if (!h || !h.snap || (h.snap.u === h.u && h.snap.v === h.v) || !store.editable || t.dragging) return;
      const s = view.toScreen(h.snap.u, h.snap.v);
      c.beginPath();
      c.arc(s.x, s.y, POINT_RADIUS_PX, 0, 2 * Math.PI);
      c.strokeStyle = "#ffe14d";
      c.lineWidth = 1.5;
      c.setLineDash([2, 2]);
      c.stroke();
      c.setLineDash([]);
    },

    /** Every pane's points, the worst residual's label and the snap flash (any tool). */
    drawLayer(c, view) {
      const model = store.model;
      if (!model) return;
      const now = performance.now();
      if (t.flash && now < t.flash.until) { // where the click was, and where the point went
        const a = view.toScreen(...t.flash.from), b = view.toScreen(...t.flash.to);
        c.save();
        c.globalAlpha = Math.min(1, (t.flash.until - now) / 400);
        c.strokeStyle = "#ffe14d";
        c.lineWidth = 2;
        c.setLineDash([3, 3]);
        c.beginPath(); c.moveTo(a.x, a.y); c.lineTo(b.x, b.y); c.stroke();
        c.setLineDash([]);
        c.beginPath(); c.arc(a.x, a.y, 3, 0, 2 * Math.PI); c.stroke();
        c.restore();
        view.invalidate();
      }
      const d = t.dragging;
      const sp = store.selectedPoint;
      for (const id of model.ids) {
        if (ctx.flags?.isHidden(id)) continue; // hidden instance: not drawn (visibility.js)
        const selected = id === store.selectedId;
        const fit = store.fits.get(id);
        const worst = worstPoint(fit);
        model.get(id).forEach((p0, index) => {
          const p = d && d.id === id && d.index === index ? [d.u, d.v] : p0;
          const s = view.toScreen(p[0], p[1]);
          if (index === worst) { // coloured by the residual scale (amber: check, red: off)
            const r = fit.residuals_mm[index];
            const color = RESIDUAL_COLORS[pointClass(fit, index)];
            c.beginPath();
            c.arc(s.x, s.y, POINT_RADIUS_PX + 5, 0, 2 * Math.PI);
            c.strokeStyle = color;
            c.lineWidth = 2.5;
            c.stroke();
            label(c, `${r > 0 ? "+" : ""}${r.toFixed(1)} mm`, s.x + 12, s.y - 12, color);
          }
          c.beginPath();
          c.arc(s.x, s.y, POINT_RADIUS_PX + (selected ? 1 : 0), 0, 2 * Math.PI);
          c.fillStyle = cssColor(id);
          c.fill();
          c.lineWidth = 1.5;
          c.strokeStyle = "rgba(0,0,0,0.85)";
          c.stroke();
          if (sp && sp.id === id && sp.index === index) {
            c.beginPath();
            c.arc(s.x, s.y, POINT_RADIUS_PX + 3.5, 0, 2 * Math.PI);
            c.strokeStyle = "#ffffff";
            c.lineWidth = 2;
            c.stroke();
          }
          if (selected) label(c, String(index + 1), s.x + 8, s.y + 10, "#ffffff");
        });
      }
    },

    /** Move the selected point by (dx, dy) pixels (arrow keys; repeated nudges: one undo step). */
    nudge(dx, dy) {
      const sp = store.selectedPoint;
      if (!sp || !store.editable) return;
      const [w, h] = size();
      const p = store.model.get(sp.id)[sp.index];
      const u = clamp(p[0] + dx, 0, w - 1), v = clamp(p[1] + dy, 0, h - 1);
      store.model.movePoint(sp.id, sp.index, u, v, { coalesce: `nudge:${sp.id}:${sp.index}` });
      ctx.info(`point ${sp.index + 1} at (${u}, ${v})`);
    },

    deleteSelected() {
      const sp = store.selectedPoint;
      if (!sp || !store.editable) return;
      store.model.removePoint(sp.id, sp.index);
      const n = store.model.count(sp.id);
      store.set({ selectedPoint: n ? { id: sp.id, index: Math.min(sp.index, n - 1) } : null });
    },

    /** Arrow keys nudge the selected point, Delete / Backspace deletes it (any tool). */
    onPointKey(ev) {
      const arrows = { ArrowLeft: [-1, 0], ArrowRight: [1, 0], ArrowUp: [0, -1], ArrowDown: [0, 1] };
      if (ev.key in arrows) {
        if (!store.selectedPoint) return false;
        const step = ev.shiftKey ? 10 : 1;
        t.nudge(arrows[ev.key][0] * step, arrows[ev.key][1] * step);
        return true;
      }
      if (ev.key === "Delete" || ev.key === "Backspace") { t.deleteSelected(); return true; }
      return false;
    },
  };
  return t;
}
