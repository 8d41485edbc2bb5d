// The annotate page's store: the few values the page's parts share (the sample, the user,
// the models, the selection, the fits, the composite mask), read through getters and
// changed only through `set` (or the named actions the page adds), with change events.
// Pure data (no DOM).
//
//   const store = createStore({ selectedId: null, fits: new Map() });
//   store.selectedId;                        // read
//   store.set({ selectedId: 3 });            // write: subscribers hear ["selectedId"]
//   const off = store.subscribe((keys, s) => { ... }, ["selectedId", "fits"]);
//
// A key not given to createStore cannot be set (a typo is an error, not a new field), and
// assigning a getter (`store.selectedId = 3`) throws in module code: every write is a `set`.

export class Store {
  constructor(initial) {
    this._values = { ...initial };
    this._subs = new Set();
    for (const key of Object.keys(this._values)) {
      Object.defineProperty(this, key, { get: () => this._values[key], enumerable: true });
    }
  }

  get(key) { return this._values[key]; }

  /** Change some values; subscribers hear the keys that changed (by identity). */
  set(patch) {
    const changed = [];
    for (const [key, value] of Object.entries(patch)) {
      if (!(key in this._values)) throw new Error(`store: unknown key ${key}`);
      if (this._values[key] !== value) {
        this._values[key] = value;
        changed.push(key);
      }
    }
    if (changed.length) this._emit(changed);
    return changed;
  }

  /** Tell subscribers that `key` changed in place (e.g. a Map refilled). */
  touch(...keys) { this._emit(keys); }

  /** fn(keys, store) after each change of one of `keys` (all keys when omitted). */
  subscribe(fn, keys = null) {
    const entry = { fn, keys: keys ? new Set(keys) : null };
    this._subs.add(entry);
    return () => this._subs.delete(entry);
  }

  _emit(keys) {
    for (const { fn, keys: want } of [...this._subs]) {
      if (!want || keys.some((k) => want.has(k))) fn(keys, this);
    }
  }
}

export function createStore(initial) { return new Store(initial); }
