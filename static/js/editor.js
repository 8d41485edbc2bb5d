// The annotation being edited: points per glass instance, with undo / redo over every
// edit. Pure data (no DOM), so it is easy to test. Points are [u, v] integer pixels.

export class AnnotationModel {
  /** ids: the sample's instance ids (1..K) in display order. */
  constructor(ids) {
    this.ids = [...ids];
    this.points = new Map(this.ids.map((id) => [id, []]));
    this.undoStack = [];
    this.redoStack = [];
    this.revision = 0; // bumps on every change (edits, undo, redo, load)
    this.listeners = new Set();
    this._coalesceKey = null;
    this._coalesceUntil = 0;
  }

  onChange(fn) { this.listeners.add(fn); return () => this.listeners.delete(fn); }

  _emit(kind) {
    this.revision += 1;
    for (const fn of this.listeners) fn(kind, this);
  }

  _snapshot() {
    return new Map([...this.points].map(([id, pts]) => [id, pts.map((p) => [p[0], p[1]])]));
  }

  /** Share `history` (history.js) with other models: one undo / redo for all. */
  useHistory(history) { this.history = history; }

  /** For a shared History: restore a snapshot taken by _snapshot(). */
  _restore(snapshot, kind) {
    this.points = new Map([...snapshot].map(([id, pts]) => [id, pts.map((p) => [p[0], p[1]])]));
    this.ids = [...this.points.keys()];
    this._coalesceKey = null;
    this._emit(kind);
  }

  /** Run `mutate` as one undoable edit. `coalesce`: a key that merges repeated edits
   * (e.g. nudges of the same point) made within a second into one undo step. */
  edit(mutate, { coalesce = null } = {}) {
    if (this.history) {
      const before = this._snapshot();
      const result = mutate(this.points);
      this.ids = [...this.points.keys()];
      this.history.record(this, before, this._snapshot(), { coalesce });
      this._emit("edit");
      return result;
    }
    const now = performance.now();
    const merge = coalesce !== null && coalesce === this._coalesceKey && now < this._coalesceUntil;
    const before = this._snapshot();
    const result = mutate(this.points);
    if (!merge) {
      this.undoStack.push(before);
      if (this.undoStack.length > 500) this.undoStack.shift();
    }
    this.redoStack = [];
    this._coalesceKey = coalesce;
    this._coalesceUntil = now + 1000;
    this._emit("edit");
    return result;
  }

  get canUndo() { return this.history ? this.history.canUndo : this.undoStack.length > 0; }
  get canRedo() { return this.history ? this.history.canRedo : this.redoStack.length > 0; }

  undo() {
    if (this.history) return this.history.undo();
    if (!this.canUndo) return false;
    this.redoStack.push(this._snapshot());
    this.points = this.undoStack.pop();
    this._coalesceKey = null;
    this._emit("undo");
    return true;
  }

  redo() {
    if (this.history) return this.history.redo();
    if (!this.canRedo) return false;
    this.undoStack.push(this._snapshot());
    this.points = this.redoStack.pop();
    this._coalesceKey = null;
    this._emit("redo");
    return true;
  }

  /** Replace everything (from the server); clears the history unless keepHistory. */
  load(instances, { keepHistory = false } = {}) {
    const before = this._snapshot();
    this.points = new Map(this.ids.map((id) => [id, []]));
    for (const inst of instances || []) {
      const id = inst.mask_id;
      if (!this.points.has(id)) {
        this.ids.push(id);
        this.points.set(id, []);
      }
      this.points.get(id).push(...inst.points.map((p) => [Math.round(p[0]), Math.round(p[1])]));
    }
    if (keepHistory) {
      if (this.history) this.history.record(this, before, this._snapshot());
      else this.undoStack.push(before);
      this.redoStack = [];
    } else {
      if (this.history) this.history.clear();
      this.undoStack = [];
      this.redoStack = [];
    }
    this._coalesceKey = null;
    this._emit("load");
  }

  /** Add instance `id` (no points) if it is not there: one undoable edit. */
  addInstance(id) {
    if (this.points.has(id)) return;
    this.edit((pts) => { pts.set(id, []); });
  }

  /** Remove instance `id` and its points: one undoable edit. */
  removeInstance(id) {
    if (!this.points.has(id)) return;
    this.edit((pts) => { pts.delete(id); });
  }

  get(id) { return this.points.get(id) || []; }

  count(id) { return this.get(id).length; }

  total() { let n = 0; for (const pts of this.points.values()) n += pts.length; return n; }

  addPoint(id, u, v) {
    return this.edit((pts) => { pts.get(id).push([u, v]); return pts.get(id).length - 1; });
  }

  movePoint(id, index, u, v, { coalesce = null } = {}) {
    this.edit((pts) => { pts.get(id)[index] = [u, v]; }, { coalesce });
  }

  removePoint(id, index) {
    this.edit((pts) => { pts.get(id).splice(index, 1); });
  }

  /** The nearest point to (u, v) within `radius` image pixels: {id, index} or null. */
  nearest(u, v, radius) {
    let best = null;
    for (const [id, pts] of this.points) {
      pts.forEach((p, index) => {
        const d = Math.hypot(p[0] - u, p[1] - v);
        if (d <= radius && (!best || d < best.d)) best = { id, index, d };
      });
    }
    return best ? { id: best.id, index: best.index } : null;
  }

  /** Request body instances: those with points, as {mask_id, points}. */
  toJSON() {
    const out = [];
    for (const id of this.ids) {
      const pts = this.get(id);
      if (pts.length) out.push({ mask_id: id, points: pts.map((p) => [p[0], p[1]]) });
    }
    return out;
  }

  /** A stable key of the content (to compare with what was saved). */
  key() { return JSON.stringify(this.toJSON()); }
}
