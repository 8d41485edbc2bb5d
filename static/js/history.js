// One undo / redo history shared by several models (the clicked points and the glass
// masks), so Ctrl+Z undoes the last edit whatever it was. Pure data (no DOM).
//
// A model takes part by implementing `_snapshot()` (an immutable copy of its state) and
// `_restore(snapshot, kind)` (kind "undo" | "redo"; it emits its own change event), and
// by calling `history.record(model, before, after)` after each edit. Edits made inside
// `history.group(fn)` become one step, even across models.

export class History {
  constructor({ limit = 300 } = {}) {
    this.limit = limit;
    this.undoStack = [];
    this.redoStack = [];
    this.listeners = new Set();
    this._group = null;
    this._coalesceKey = null;
    this._coalesceUntil = 0;
  }

  onChange(fn) { this.listeners.add(fn); return () => this.listeners.delete(fn); }

  _emit(kind) { for (const fn of this.listeners) fn(kind, this); }

  get canUndo() { return this.undoStack.length > 0; }
  get canRedo() { return this.redoStack.length > 0; }

  /** One model's edit: its state before and after. `coalesce`: a key merging repeated
   * edits with the same key made within a second into one step (e.g. nudges). */
  record(target, before, after, { coalesce = null } = {}) {
    const change = { target, before, after };
    if (this._group) { this._group.push(change); return; }
    const now = performance.now();
    const last = this.undoStack[this.undoStack.length - 1];
    if (coalesce !== null && coalesce === this._coalesceKey && now < this._coalesceUntil
        && last && last.length === 1 && last[0].target === target) {
      last[0].after = after;
    } else {
      this.undoStack.push([change]);
      if (this.undoStack.length > this.limit) this.undoStack.shift();
    }
    this._coalesceKey = coalesce;
    this._coalesceUntil = now + 1000;
    this.redoStack = [];
    this._emit("record");
  }

  /** Run fn; every change recorded meanwhile is one undo step. Returns fn's result. */
  group(fn) {
    if (this._group) return fn(); // nested: part of the outer group
    this._group = [];
    let result;
    try {
      result = fn();
    } finally {
      const changes = this._group;
      this._group = null;
      if (changes.length) {
        // one change per target: the first before, the last after
        const merged = new Map();
        for (const c of changes) {
          const m = merged.get(c.target);
          if (m) m.after = c.after; else merged.set(c.target, { ...c });
        }
        this.undoStack.push([...merged.values()]);
        if (this.undoStack.length > this.limit) this.undoStack.shift();
        this.redoStack = [];
        this._coalesceKey = null;
        this._emit("record");
      }
    }
    return result;
  }

  undo() {
    const step = this.undoStack.pop();
    if (!step) return false;
    for (const c of [...step].reverse()) c.target._restore(c.before, "undo");
    this.redoStack.push(step);
    this._coalesceKey = null;
    this._emit("undo");
    return true;
  }

  redo() {
    const step = this.redoStack.pop();
    if (!step) return false;
    for (const c of step) c.target._restore(c.after, "redo");
    this.undoStack.push(step);
    this._coalesceKey = null;
    this._emit("redo");
    return true;
  }

  clear() {
    this.undoStack = [];
    this.redoStack = [];
    this._coalesceKey = null;
    this._emit("clear");
  }
}
