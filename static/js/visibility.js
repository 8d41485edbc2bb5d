// Per-instance hide and lock on the annotate page, as CVAT has them: an eye and a lock per
// instance in the instance list. A hidden instance is not drawn (its glass, points and
// ghost points); a locked one cannot be changed by any tool or key: the guard sits on the
// models themselves (the points' AnnotationModel and the glass MaskModel), so whatever
// tool, key or button tries an edit that would change a locked instance, the edit is
// refused as a whole (nothing to undo) and a message says why. Page-only state: it is
// not saved and does not change what the server stores.

export class InstanceFlags {
  constructor() {
    this.hidden = new Set();
    this.locked = new Set();
    this.listeners = new Set();
  }

  onChange(fn) { this.listeners.add(fn); return () => this.listeners.delete(fn); }

  _emit() { for (const fn of this.listeners) fn(this); }

  isHidden(id) { return this.hidden.has(id); }

  isLocked(id) { return this.locked.has(id); }

  toggleHidden(id) { this._toggle(this.hidden, id); }

  toggleLocked(id) { this._toggle(this.locked, id); }

  _toggle(set, id) {
    if (set.has(id)) set.delete(id); else set.add(id);
    this._emit();
  }
}

function lockedChanged(flags, before, after) {
  for (const id of flags.locked) {
    const a = before.get(id), b = after.get(id);
    if (a === b) continue;
    if (Array.isArray(a) && Array.isArray(b) && JSON.stringify(a) === JSON.stringify(b)) continue;
    return id;
  }
  return null;
}

/**
 * Refuse every edit of `points` (AnnotationModel: edit(mutate) over a Map id -> points)
 * and `masks` (MaskModel: edit(fn) over a Map id -> entry, commitLive(before) after live
 * drags and strokes) that would change a locked instance. `refused(id)` is told which.
 */
export function guardLocked(flags, { points = null, masks = null, refused = () => {} } = {}) {
  const copyPoints = (m) => new Map([...m].map(([id, pts]) => [id, pts.map((p) => [p[0], p[1]])]));
  if (points) {
    const edit = points.edit.bind(points);
    points.edit = (mutate, opts) => {
      if (flags.locked.size) {
        const before = copyPoints(points.points);
        const trial = copyPoints(points.points);
        mutate(trial); // a dry run on a copy: the edit is pure on its Map
        const id = lockedChanged(flags, before, trial);
        if (id !== null) { refused(id); return undefined; }
      }
      return edit(mutate, opts);
    };
  }
  if (masks) {
    const edit = masks.edit.bind(masks);
    masks.edit = (fn, opts) => {
      if (flags.locked.size) {
        const trial = new Map(masks.instances);
        fn(trial);
        const id = lockedChanged(flags, masks.instances, trial);
        if (id !== null) { refused(id); return undefined; }
      }
      return edit(fn, opts);
    };
    const commitLive = masks.commitLive.bind(masks);
    masks.commitLive = (before, kind) => {
      const id = flags.locked.size ? lockedChanged(flags, before, masks.instances) : null;
      if (id !== null) { // a live drag or stroke reached a locked instance: put it back
        masks._restore(before, "edit");
        refused(id);
        return;
      }
      commitLive(before, kind);
    };
  }
}

const svg = (body) => `<svg viewBox="0 0 16 16" width="15" height="15" aria-hidden="true" fill="none" `
  + `stroke="currentColor" stroke-width="1.5" stroke-linecap="round" stroke-linejoin="round">${body}</svg>`;
const ICONS = {
  eye: svg('<path d="M1 8s2.5-5 7-5 7 5 7 5-2.5 5-7 5-7-5-7-5z"/><circle cx="8" cy="8" r="2"/>'),
  eyeOff: svg('<path d="M1 8s2.5-5 7-5 7 5 7 5-2.5 5-7 5-7-5-7-5z"/><path d="M2 2l12 12"/>'),
  locked: svg('<rect x="3" y="7" width="10" height="7" rx="1"/><path d="M5 7V5a3 3 0 0 1 6 0v2"/>'),
  unlocked: svg('<rect x="3" y="7" width="10" height="7" rx="1"/><path d="M5 7V5a3 3 0 0 1 5.8-1"/>'),
};

/** Hidden instances: the glass overlay of `masks` (MaskModel.draw) leaves them out, and
 * `points.nearest` (what a press can grab) skips hidden and locked instances' points. */
export function applyHidden(flags, { points = null, masks = null } = {}) {
  if (masks && !masks._drawsFlags) {
    const draw = masks.draw.bind(masks);
    masks._drawsFlags = true;
    masks.draw = (ctx, opts) => {
      if (!flags.hidden.size) return draw(ctx, opts);
      const all = masks.instances;
      masks.instances = new Map([...all].filter(([id]) => !flags.hidden.has(id)));
      try {
        return draw(ctx, { ...opts, selectedId: flags.hidden.has(opts.selectedId) ? null : opts.selectedId });
      } finally {
        masks.instances = all;
      }
    };
  }
  if (points && !points._nearestFlags) {
    const nearest = points.nearest.bind(points);
    points._nearestFlags = true;
    points.nearest = (u, v, radius) => {
      if (!flags.hidden.size && !flags.locked.size) return nearest(u, v, radius);
      let best = null;
      for (const [id, pts] of points.points) {
        if (flags.hidden.has(id) || flags.locked.has(id)) continue;
        pts.forEach((p, index) => {
          const d = Math.hypot(p[0] - u, p[1] - v);
          if (d <= radius && (!best || d < best.d)) best = { id, index, d };
        });
      }
      return best ? { id: best.id, index: best.index } : null;
    };
  }
}

/** A brush or eraser stroke that starts while the selected instance is locked is stopped
 * before the tool sees it (no live preview to take back); `refused(id)` says why. */
export function stopStrokesOnLocked(flags, canvas, selectedId, refused) {
  const onDown = (ev) => {
    const id = selectedId();
    if (ev.button !== 0 || !flags.isLocked(id)) return;
    if (document.body.dataset.tool !== "brush" && document.body.dataset.tool !== "eraser") return;
    ev.stopImmediatePropagation();
    ev.preventDefault();
    refused(id);
  };
  canvas.parentElement.addEventListener("pointerdown", onDown, true); // capture: before the canvas
}

/** The eye and the lock buttons of instance `id` for its row in the instance list. */
export function flagButtons(flags, id) {
  const box = document.createElement("span");
  box.className = "instance-flags";
  const eye = document.createElement("button");
  eye.type = "button";
  eye.className = "flag-hide";
  const hidden = flags.isHidden(id);
  eye.setAttribute("aria-pressed", String(hidden));
  eye.innerHTML = hidden ? ICONS.eyeOff : ICONS.eye;
  eye.title = hidden ? `Show instance ${id} (its glass and points are hidden)`
    : `Hide instance ${id}: its glass and points are not drawn (nothing is deleted)`;
  eye.setAttribute("aria-label", eye.title);
  eye.addEventListener("click", (ev) => { ev.stopPropagation(); flags.toggleHidden(id); });
  const lock = document.createElement("button");
  lock.type = "button";
  lock.className = "flag-lock";
  const locked = flags.isLocked(id);
  lock.setAttribute("aria-pressed", String(locked));
  lock.innerHTML = locked ? ICONS.locked : ICONS.unlocked;
  lock.title = locked ? `Unlock instance ${id} (no tool can change it while locked)`
    : `Lock instance ${id}: no tool or key can change its glass or points`;
  lock.setAttribute("aria-label", lock.title);
  lock.addEventListener("click", (ev) => { ev.stopPropagation(); flags.toggleLocked(id); });
  box.append(eye, lock);
  return box;
}
