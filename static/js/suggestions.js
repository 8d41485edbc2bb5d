// Suggested frame points on the annotate page (POST /api/samples/{stem}/suggest).
//
// Each glass pane without points shows its suggestion as ghost points (hollow, dashed)
// with its live fit (the fit of exactly those points: RMS, hull match, border jump) and
// the suggestion's confidence. One key accepts the selected pane's suggestion (A), another
// every pane's (Shift+A); accepted points are ordinary points (drag, delete, undo).
//
// Every saved instance records its source: "suggested" (accepted unchanged), "edited" (a
// suggestion that was then changed) or "manual". The source is worked out from the
// points at save time (withSources), so undoing an edit back to the suggestion makes it
// "suggested" again.

import { api, sampleUrl, toast } from "./api.js";
import { cssColor } from "./colors.js";
import { plural } from "./text.js";

/** Keys (KeyboardEvent.key): accept the selected pane's suggestion / every pane's. */
export const ACCEPT_KEY = "a";
export const ACCEPT_ALL_KEY = "A";
const GHOST_RADIUS_PX = 6;
/** A label keeps this many screen pixels clear of every point (ghost or real). */
const LABEL_CLEARANCE_PX = 4;
const POINT_RADIUS_PX = 6; // real points as annotate.js draws them (5 px, 6 selected)

const keyOf = (points) => JSON.stringify(points.map((p) => [Math.round(p[0]), Math.round(p[1])]));

/**
 * The source of an instance's points, given its origin record (or undefined):
 * {source, key} is what the points were when they were accepted or loaded, prev the
 * same before an acceptance.
 */
export function sourceFor(origin, points) {
  if (!origin) return "manual";
  const key = keyOf(points);
  if (key === origin.key) return origin.source;
  if (origin.prev && key === origin.prev.key) return origin.prev.source;
  return origin.source === "suggested" || origin.source === "edited" ? "edited" : "manual";
}

export class Suggestions {
  /**
   * stem: the sample. model: the AnnotationModel. selectedId(): the selected pane.
   * editable(): whether edits are allowed. onChange(): redraw the list and canvas.
   * hidden(id), locked(id): the instance's hide and lock (visibility.js): hidden panes show
   * no ghosts, locked ones take no suggestion.
   */
  constructor({ stem, model, selectedId, editable, onChange, hidden = () => false, locked = () => false }) {
    this.hidden = hidden;
    this.locked = locked;
    this.stem = stem;
    this.model = model;
    this.selectedId = selectedId;
    this.editable = editable;
    this.onChange = onChange || (() => {});
    this.byId = new Map(); // mask_id -> suggestion (with points)
    this.origin = new Map(); // mask_id -> {source, key, prev}
    this.reason = null;
    this.threshold = 0.8;
    this.state = "loading"; // loading | ready | none | error
  }

  /**
   * Fetch the suggestions (never throws: a failure only means no ghosts). Called again
   * after a mask save (the suggestions follow the mask); only the latest answer counts.
   */
  async load() {
    const run = (this._run = (this._run || 0) + 1);
    try {
      const res = await api(sampleUrl(this.stem, "/suggest"), { method: "POST" });
      if (run !== this._run) return this;
      this.threshold = res.confident_threshold ?? this.threshold;
      this.reason = res.reason || null;
      this.byId = new Map(res.instances.filter((s) => s.points.length).map((s) => [s.mask_id, s]));
      this.state = this.byId.size ? "ready" : "none";
    } catch (err) {
      if (run !== this._run) return this;
      this.state = "error";
      this.reason = err.message;
      toast(`Suggestions unavailable: ${err.message}`, "info", 4000);
    }
    document.body.dataset.suggestions = this.state;
    this.onChange();
    return this;
  }

  /** Remember where saved instances came from (after loading or reloading them). */
  loadSaved(instances) {
    this.origin.clear();
    for (const inst of instances || []) {
      if (inst.mask_id && (inst.source === "suggested" || inst.source === "edited")) {
        this.origin.set(inst.mask_id, { source: inst.source, key: keyOf(inst.points) });
      }
    }
  }

  /** The suggestion of pane `id` if the pane has no points yet (its ghosts are shown). */
  ghost(id) {
    const s = this.byId.get(id);
    return s && this.model.count(id) === 0 ? s : null;
  }

  /** Accept pane `id`'s suggestion (replacing its points; undoable). */
  accept(id) {
    const s = this.byId.get(id);
    if (!this.editable()) return false;
    if (!s) { toast(`No suggestion for instance ${id}.`, "info", 3000); return false; }
    if (this.locked(id)) { toast(`Instance ${id} is locked: unlock it (the lock in the instance list) to accept its suggestion.`, "info", 4000); return false; }
    const before = this.model.get(id);
    this._remember(id, before, s.points);
    this.model.edit((pts) => { pts.set(id, s.points.map((p) => [p[0], p[1]])); });
    if (before.length) toast(`Instance ${id}: replaced ${plural(before.length, "point")} by the suggestion (Ctrl+Z undoes).`, "info", 4000);
    return true;
  }

  /** Accept every suggestion of a pane without points (one undoable edit). */
  acceptAll() {
    if (!this.editable()) return 0;
    const ids = [...this.byId.keys()].filter((id) => this.model.count(id) === 0 && this.model.points.has(id)
      && !this.locked(id));
    if (!ids.length) { toast("No pane without points has a suggestion.", "info", 3000); return 0; }
    for (const id of ids) this._remember(id, [], this.byId.get(id).points);
    this.model.edit((pts) => { for (const id of ids) pts.set(id, this.byId.get(id).points.map((p) => [p[0], p[1]])); });
    return ids.length;
  }

  _remember(id, before, points) {
    const old = this.origin.get(id);
    this.origin.set(id, {
      source: "suggested", key: keyOf(points),
      prev: { key: keyOf(before), source: sourceFor(old, before) },
    });
  }

  /** Request instances with their `source` (instances without a mask id keep theirs). */
  withSources(instances) {
    return instances.map((i) => (i.mask_id
      ? { ...i, source: sourceFor(this.origin.get(i.mask_id), i.points) }
      : { ...i, source: i.source || "manual" }));
  }

  /** The source the pane's current points would be saved with. */
  sourceOf(id) { return sourceFor(this.origin.get(id), this.model.get(id)); }

  /** Keyboard: A accepts the selected pane's suggestion, Shift+A every pane's. */
  onKey(ev) {
    if (ev.key === ACCEPT_ALL_KEY) { ev.preventDefault(); this.acceptAll(); return true; }
    if (ev.key === ACCEPT_KEY) {
      ev.preventDefault();
      const id = this.selectedId();
      if (id !== null && id !== undefined) this.accept(id);
      return true;
    }
    return false;
  }

  /** Ghost points and the live fit of the selected pane's suggestion; its label is put
   * where it covers no point (labelPlace). `this.drawnLabel` keeps the label's box (CSS px,
   * canvas-relative) for tests. */
  draw(ctx, view) {
    const sel = this.selectedId();
    this.drawnLabel = null;
    let pending = null;
    for (const id of this.model.ids) {
      const s = this.ghost(id);
      if (!s || this.hidden(id)) continue;
      const selected = id === sel;
      ctx.save();
      ctx.globalAlpha = selected ? 0.95 : 0.6;
      ctx.setLineDash([3, 3]);
      ctx.lineWidth = selected ? 2.5 : 1.5;
      ctx.strokeStyle = cssColor(id);
      let cx = 0, cy = 0;
      for (const p of s.points) {
        const q = view.toScreen(p[0], p[1]);
        cx += q.x; cy += q.y;
        ctx.beginPath();
        ctx.arc(q.x, q.y, GHOST_RADIUS_PX, 0, 2 * Math.PI);
        ctx.stroke();
      }
      ctx.restore();
      if (selected) {
        const n = s.points.length;
        const low = s.confidence < this.threshold;
        pending = { text: `suggested · ${fitText(s)}${low ? " (low: see the list)" : ""} · press A to accept`,
                    x: cx / n, y: cy / n, color: low ? "#ffd36b" : "#9dffb0" };
      }
    }
    if (pending) { // after every ghost: the label is drawn over none of them
      this.drawnLabel = ghostLabel(ctx, pending.text, pending.x, pending.y, pending.color,
                                   this._pointsOnScreen(view));
    }
  }

  /** Screen positions and radii of every point drawn: ghosts and real points. */
  _pointsOnScreen(view) {
    const out = [];
    for (const id of this.model.ids) {
      if (this.hidden(id)) continue;
      const s = this.ghost(id);
      if (s) for (const p of s.points) out.push({ ...view.toScreen(p[0], p[1]), r: GHOST_RADIUS_PX + 2 });
      for (const p of this.model.get(id)) out.push({ ...view.toScreen(p[0], p[1]), r: POINT_RADIUS_PX + 2 });
    }
    return out;
  }

  /** Add each pane's suggestion (or why it has none) to the instance list. */
  decorate(list) {
    for (const li of list.querySelectorAll("li.instance[data-mask-id]")) {
      const id = Number(li.dataset.maskId);
      const n = this.model.count(id);
      if (n) {
        const src = this.sourceOf(id);
        if (src !== "manual") {
          const tag = document.createElement("p");
          tag.className = `source-tag source-${src}`;
          tag.textContent = src === "suggested" ? "source: suggested (accepted unchanged)" : "source: edited suggestion";
          li.append(tag);
        }
        continue;
      }
      const s = this.byId.get(id);
      if (!s) continue;
      const box = document.createElement("div");
      const low = s.confidence < this.threshold;
      box.className = "suggestion" + (low ? " low" : "");
      const p = document.createElement("p");
      p.textContent = `Suggestion: ${s.points.length} points, ${fitText(s)}`;
      p.title = "Ghost points: the frame points the sensor suggests for this pane, with the fit they give";
      const btn = document.createElement("button");
      btn.type = "button";
      btn.className = "accept-suggestion";
      btn.textContent = "Accept (A)";
      btn.title = "Make the suggested points this pane's points (Shift+A: every pane)";
      btn.disabled = !this.editable();
      btn.addEventListener("click", (ev) => { ev.stopPropagation(); this.accept(id); });
      const explain = document.createElement("p");
      explain.className = "confidence-explained";
      explain.textContent = CONFIDENCE_TEXT + " " + confidenceAdvice(s, this.threshold);
      explain.title = CONFIDENCE_TIP;
      box.append(p, btn, explain);
      if (s.warnings.length) {
        const ul = document.createElement("ul");
        ul.className = "warnings";
        for (const w of s.warnings) {
          const item = document.createElement("li");
          item.textContent = w.message;
          item.title = w.code;
          ul.append(item);
        }
        box.append(ul);
      }
      li.append(box);
    }
  }
}

// What the confidence number means (issue 22): bench_suggest.py's reliability table is
// what calibrates it (>= 98 % of confident suggestions within 1 % on its suites).
const CONFIDENCE_TEXT = "Confidence: how likely this plane is within 1 % of the pane's true depth "
  + "(fit residuals, frame in view, points' agreement).";
const CONFIDENCE_TIP = "From the ring plane's residuals, the share of the pane's outline in view with "
  + "coplanar frame (sides on the image border left out) and the suggested points' agreement with it. "
  + "0.8 or more: confident (in the benchmark 98 % or more of these are within 1 % of the exact depth); "
  + "below 0.8 the warnings say what is missing: check the points before accepting";

/** What this suggestion's confidence says, beside its RMS, and what to do about it: a small
 * RMS with a low confidence is the case that puzzles (the points fit one plane, but the
 * plane is not known to be the pane's). */
export function confidenceAdvice(s, threshold) {
  const c = s.confidence.toFixed(2);
  const rms = s.fit && s.fit.rms_mm != null ? `RMS ${s.fit.rms_mm.toFixed(1)} mm` : null;
  if (s.confidence >= threshold) {
    return `Confidence ${c} (${threshold} or more: confident): press A to accept, then look the points over.`;
  }
  return `Confidence ${c} is below ${threshold}`
    + (rms ? `, although ${rms} is small: the RMS only says these points lie on one plane, ` : ": ")
    + "not that the plane is the pane's (its frame may be out of view or not flat). "
    + "Check the points before accepting: each on the frame, none on a wall behind or on furniture; "
    + "or click the frame yourself.";
}

function fitText(s) {
  const rms = s.fit && s.fit.rms_mm != null ? `RMS ${s.fit.rms_mm.toFixed(1)} mm` : "RMS —";
  return `${rms}, confidence ${s.confidence.toFixed(2)}`;
}

function circleHitsBox(c, b, pad) {
  const dx = Math.max(b.x - c.x, 0, c.x - (b.x + b.w));
  const dy = Math.max(b.y - c.y, 0, c.y - (b.y + b.h));
  return dx * dx + dy * dy < (c.r + pad) * (c.r + pad);
}

/**
 * Where a w x h label near (x, y) covers none of `points` ({x, y, r}) inside a view of
 * width x height: the first clear box of centred, above, below, beside, then rings further
 * out; when none is clear, the one covering the fewest. Returns {x, y, w, h} (top left).
 */
export function labelPlace(x, y, w, h, points, width, height, pad = LABEL_CLEARANCE_PX) {
  const clampBox = (bx, by) => ({
    x: Math.max(2, Math.min(bx, width - w - 2)), y: Math.max(2, Math.min(by, height - h - 2)), w, h,
  });
  const hits = (b) => points.reduce((n, c) => n + (circleHitsBox(c, b, pad) ? 1 : 0), 0);
  let best = null, bestHits = Infinity;
  const tryAt = (bx, by) => {
    const b = clampBox(bx, by);
    const n = hits(b);
    if (n < bestHits) { best = b; bestHits = n; }
    return n === 0;
  };
  if (tryAt(x - w / 2, y - h / 2)) return best;
  for (let ring = 1; ring <= 24; ring++) {
    const d = ring * (h * 0.75);
    for (const [dx, dy] of [[0, -1], [0, 1], [-1, 0], [1, 0], [-1, -1], [1, -1], [-1, 1], [1, 1]]) {
      const bx = x - w / 2 + dx * (d + w / 2 * Math.abs(dx));
      const by = y - h / 2 + dy * d;
      if (tryAt(bx, by)) return best;
    }
  }
  return best;
}

function ghostLabel(ctx, text, x, y, color, points) {
  ctx.save();
  ctx.font = "600 12px system-ui, sans-serif";
  ctx.textBaseline = "middle";
  const w = ctx.measureText(text).width + 8, h = 20;
  const box = labelPlace(x, y, w, h, points, ctx.canvas.clientWidth || ctx.canvas.width,
                         ctx.canvas.clientHeight || ctx.canvas.height);
  ctx.fillStyle = "rgba(0,0,0,0.75)";
  ctx.fillRect(box.x, box.y, box.w, box.h);
  ctx.fillStyle = color;
  ctx.fillText(text, box.x + 4, box.y + h / 2);
  ctx.restore();
  return box;
}
