// Polygon tool (G): click vertices, close on the first one or with Enter (Shift: add the
// polygon to the selected instance); drag a vertex of the selected instance, Alt-click or
// Delete removes one, a press on an edge inserts one.

import { clamp } from "../mask_tools.js";

const GRAB_PX = 9;

function distToSegment(u, v, a, b) {
  const dx = b[0] - a[0], dy = b[1] - a[1];
  const len2 = dx * dx + dy * dy;
  const t = len2 ? clamp(((u - a[0]) * dx + (v - a[1]) * dy) / len2, 0, 1) : 0;
  return { d: Math.hypot(u - (a[0] + t * dx), v - (a[1] + t * dy)), t };
}

/** Vertex positions: half pixels, inside the image's outer edges. */
export function clampVertex(u, v, width, height) {
  return [clamp(Math.round(u * 2) / 2, -0.5, width - 0.5), clamp(Math.round(v * 2) / 2, -0.5, height - 0.5)];
}

export function inImage(u, v, width, height) {
  return u >= -0.5 && v >= -0.5 && u <= width - 0.5 && v <= height - 0.5;
}

/** ctx: {store, masks, view (getter), info(text), toast}. */
export function polygonTool(ctx) {
  const { masks } = ctx;
  const model = () => masks.model;
  const size = () => [model().width, model().height];
  const t = {
    name: "polygon", key: "g", label: "⬠ Polygon", edits: true, cursor: "crosshair",
    title: "Polygon (G): click vertices, close on the first one or with Enter; drag a vertex, "
      + "Alt-click or Delete removes one, click an edge inserts one",
    help: [
      ["Polygon: click, Enter, Esc, Backspace", "add a vertex, close the polygon (or click its first vertex; "
        + "Shift: add it to the selected instance), cancel it, remove its last vertex"],
      ["Polygon: drag, Alt-click, Delete; click an edge", "move a vertex of the selected instance, "
        + "remove it, remove the selected one; insert a vertex"],
    ],
    draft: null, // polygon being drawn: [[u, v], ...]
    selVertex: null, // {id, poly, index}
    dragging: null,
    hoverAt: null,
    lastRedrawMs: 0,

    deactivate() { t.draft = null; t.selVertex = null; },
    reset() { t.draft = null; t.selVertex = null; },

    closeDraft(ev = null) {
      if (!t.draft || t.draft.length < 3) return false;
      const poly = t.draft.map((p) => [p[0], p[1]]);
      t.draft = null;
      const id = masks.addShape([poly], { add: !!(ev && ev.shiftKey) });
      if (id !== null) ctx.info(`polygon closed: instance ${id} (F: use its outline as frame points)`);
      ctx.view.invalidate();
      return true;
    },

    hit(u, v) {
      if (!ctx.store.editable || !model()) return null;
      const grab = GRAB_PX / ctx.view.scale;
      if (t.draft) {
        const f = t.draft[0];
        if (t.draft.length >= 3 && Math.hypot(f[0] - u, f[1] - v) <= grab) return { kind: "close" };
        return null;
      }
      const id = ctx.store.selectedId;
      const e = id !== null ? model().get(id) : null;
      if (!e || e.kind !== "poly") return null;
      let best = null;
      e.polygons.forEach((poly, pi) => poly.forEach((p, i) => {
        const d = Math.hypot(p[0] - u, p[1] - v);
        if (d <= grab && (!best || d < best.d)) best = { kind: "vertex", id, poly: pi, index: i, d };
      }));
      if (best) return best;
      e.polygons.forEach((poly, pi) => poly.forEach((p, i) => {
        const { d } = distToSegment(u, v, p, poly[(i + 1) % poly.length]);
        if (d <= grab * 0.7 && (!best || d < best.d)) best = { kind: "edge", id, poly: pi, index: i, d, u, v };
      }));
      return best;
    },

    down(h, ev) {
      if (h.kind === "close") return;
      const m = model();
      const before = m._snapshot();
      let index = h.index;
      if (h.kind === "edge") { // insert a vertex on the edge, then drag it
        const verts = m.get(h.id).polygons[h.poly].slice();
        index = h.index + 1;
        verts.splice(index, 0, clampVertex(h.u, h.v, ...size()));
        m.setPolygonLive(h.id, h.poly, verts);
      } else if (ev.altKey) { // Alt-click removes the vertex
        m.removeVertex(h.id, h.poly, h.index);
        t.selVertex = null;
        t.dragging = { done: true };
        return;
      }
      t.selVertex = { id: h.id, poly: h.poly, index };
      t.dragging = { before, id: h.id, poly: h.poly, index, inserted: h.kind === "edge" };
      ctx.view.invalidate();
    },

    drag(_h, u, v) {
      const d = t.dragging;
      if (!d || d.done) return;
      const t0 = performance.now();
      const verts = model().get(d.id).polygons[d.poly].slice();
      verts[d.index] = clampVertex(u, v, ...size());
      model().setPolygonLive(d.id, d.poly, verts);
      ctx.view.render(); // redraw now: the drag follows the pointer within the frame
      t.lastRedrawMs = performance.now() - t0;
    },

    up(h, _u, _v, ev, { moved, cancelled }) {
      if (h.kind === "close") { if (!cancelled) t.closeDraft(ev); return; }
      const d = t.dragging;
      t.dragging = null;
      if (!d || d.done) return;
      if (cancelled) { model()._restore(d.before, "edit"); return; }
      if (moved || d.inserted) model().commitLive(d.before);
      else ctx.view.invalidate(); // a plain click selected the vertex
    },

    click(u, v) {
      if (!model() || !inImage(u, v, ...size())) return;
      if (!ctx.store.editable) return;
      t.selVertex = null;
      const p = clampVertex(u, v, ...size());
      if (t.draft) t.draft.push(p); else t.draft = [p];
      ctx.info(`polygon: ${t.draft.length} vertices (Enter closes, Esc cancels)`);
      ctx.view.invalidate();
    },

    contextMenu() {
      if (t.draft) { t.draft.pop(); if (!t.draft.length) t.draft = null; ctx.view.invalidate(); }
    },

    hover(u, v) { t.hoverAt = u === null ? null : { u, v }; },

    draw(c, view) {
      if (!model()) return;
      const sel = ctx.store.selectedId;
      const e = sel !== null ? model().get(sel) : null;
      if (e && e.kind === "poly") {
        e.polygons.forEach((poly, pi) => poly.forEach((p, i) => {
          const s = view.toScreen(p[0], p[1]);
          const sv = t.selVertex;
          const isSel = sv && sv.id === sel && sv.poly === pi && sv.index === i;
          c.fillStyle = isSel ? "#ffffff" : "#111111";
          c.strokeStyle = isSel ? "#111111" : "#ffffff";
          c.lineWidth = 1.5;
          c.fillRect(s.x - 4, s.y - 4, 8, 8);
          c.strokeRect(s.x - 4, s.y - 4, 8, 8);
        }));
      }
      if (!t.draft) return;
      c.save();
      c.strokeStyle = "#ffe14d";
      c.lineWidth = 2;
      c.beginPath();
      t.draft.forEach((p, i) => {
        const s = view.toScreen(p[0], p[1]);
        if (i) c.lineTo(s.x, s.y); else c.moveTo(s.x, s.y);
      });
      if (t.hoverAt) { const s = view.toScreen(t.hoverAt.u, t.hoverAt.v); c.lineTo(s.x, s.y); }
      c.stroke();
      t.draft.forEach((p, i) => {
        const s = view.toScreen(p[0], p[1]);
        c.fillStyle = i === 0 ? "#ffe14d" : "#ffffff";
        c.fillRect(s.x - 3.5, s.y - 3.5, 7, 7);
      });
      c.restore();
    },

    onKey(ev) {
      if (ev.ctrlKey || ev.metaKey || ev.altKey) return false;
      const key = ev.key;
      if (t.draft) {
        if (key === "Enter") {
          if (!t.closeDraft(ev)) { // fewer than 3 vertices: say so (it stays open)
            const n = t.draft.length;
            ctx.toast(`A polygon needs at least 3 vertices: this one has ${n}. Click to add more, Esc cancels.`,
                      "info", 4000);
          }
          return true;
        }
        if (key === "Escape") { t.draft = null; ctx.view.invalidate(); return true; }
        if (key === "Backspace") { t.draft.pop(); if (!t.draft.length) t.draft = null; ctx.view.invalidate(); return true; }
      } else if (t.selVertex && (key === "Delete" || key === "Backspace") && !ev.shiftKey) {
        const sv = t.selVertex;
        t.selVertex = null;
        model().removeVertex(sv.id, sv.poly, sv.index);
        return true;
      }
      return false;
    },
  };
  return t;
}
