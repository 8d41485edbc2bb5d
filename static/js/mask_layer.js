// The glass mask being edited: one entry per instance, either polygons (vector, vertices
// editable) or a raster (after brush / eraser strokes), with undo / redo through a shared
// History (history.js), the composite id map (for snapping and saving), the request body
// of PUT /api/samples/{stem}/mask and the overlay drawing. No DOM besides canvases.
//
// Coordinates are image pixels [u, v] with pixel centres at integers (the API's). An
// instance entry is immutable: every edit replaces it, so a snapshot is a shallow copy
// of the Map. Later instances (Map order) are drawn over earlier ones, as on the server.

import { cssColor, instanceColor } from "./colors.js";

export const MAX_ID = 255;

/** Rasterise polygons ([[u, v], ...] each) into `out` (Uint8Array w*h) with `value`, the
 * browser's approximation of cv2.fillPoly: pixels whose centre is inside (canvas coverage
 * of at least one half), edge pixels included. */
export function rasterizePolygons(polygons, width, height, out, value = 1, scratch = null) {
  const box = polygonsBox(polygons, width, height);
  if (!box) return out;
  const [x0, y0, x1, y1] = box;
  const w = x1 - x0, h = y1 - y0;
  const canvas = scratch && scratch.width >= w && scratch.height >= h ? scratch : new OffscreenCanvas(w, h);
  const ctx = canvas.getContext("2d", { willReadFrequently: true });
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.clearRect(0, 0, w, h);
  ctx.fillStyle = "#fff";
  ctx.strokeStyle = "#fff";
  ctx.lineWidth = 1;
  for (const poly of polygons) {
    if (poly.length < 2) continue;
    ctx.beginPath();
    poly.forEach((p, i) => {
      const x = p[0] + 0.5 - x0, y = p[1] + 0.5 - y0;
      if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y);
    });
    ctx.closePath();
    ctx.fill();
  }
  const data = ctx.getImageData(0, 0, w, h).data;
  for (let y = 0; y < h; y++) {
    for (let x = 0; x < w; x++) {
      if (data[4 * (y * w + x) + 3] >= 128) out[(y + y0) * width + x + x0] = value;
    }
  }
  // vertices are always in (fillPoly draws the outline): thin shapes never vanish
  for (const poly of polygons) {
    for (const p of poly) {
      const u = Math.round(p[0]), v = Math.round(p[1]);
      if (u >= 0 && v >= 0 && u < width && v < height) out[v * width + u] = value;
    }
  }
  return out;
}

/** Integer box [x0, y0, x1, y1) covering the polygons, clipped to the image, or null. */
export function polygonsBox(polygons, width, height) {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (const poly of polygons) {
    for (const p of poly) {
      x0 = Math.min(x0, p[0]); y0 = Math.min(y0, p[1]);
      x1 = Math.max(x1, p[0]); y1 = Math.max(y1, p[1]);
    }
  }
  if (!(x1 >= x0)) return null;
  const b = [Math.max(0, Math.floor(x0) - 1), Math.max(0, Math.floor(y0) - 1),
             Math.min(width, Math.ceil(x1) + 2), Math.min(height, Math.ceil(y1) + 2)];
  return b[2] > b[0] && b[3] > b[1] ? b : null;
}

// ------------------------------------------------------------------ PNG encoding

let crcTable = null;
function crc32(bytes) {
  if (!crcTable) {
    crcTable = new Uint32Array(256);
    for (let n = 0; n < 256; n++) {
      let c = n;
      for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
      crcTable[n] = c >>> 0;
    }
  }
  let c = 0xffffffff;
  for (let i = 0; i < bytes.length; i++) c = crcTable[(c ^ bytes[i]) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

function chunk(type, data) {
  const out = new Uint8Array(12 + data.length);
  const view = new DataView(out.buffer);
  view.setUint32(0, data.length);
  for (let i = 0; i < 4; i++) out[4 + i] = type.charCodeAt(i);
  out.set(data, 8);
  view.setUint32(8 + data.length, crc32(out.subarray(4, 8 + data.length)));
  return out;
}

/** PNG bytes (8-bit greyscale, colour type 0) of `data` (Uint8Array width*height). */
export async function encodeGreyPng(width, height, data) {
  const raw = new Uint8Array(height * (width + 1));
  for (let y = 0; y < height; y++) {
    raw[y * (width + 1)] = 0; // filter: none
    raw.set(data.subarray(y * width, (y + 1) * width), y * (width + 1) + 1);
  }
  const zipped = new Uint8Array(await new Response(
    new Blob([raw]).stream().pipeThrough(new CompressionStream("deflate"))).arrayBuffer());
  const ihdr = new Uint8Array(13);
  const v = new DataView(ihdr.buffer);
  v.setUint32(0, width);
  v.setUint32(4, height);
  ihdr[8] = 8; ihdr[9] = 0; ihdr[10] = 0; ihdr[11] = 0; ihdr[12] = 0;
  const parts = [new Uint8Array([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]),
                 chunk("IHDR", ihdr), chunk("IDAT", zipped), chunk("IEND", new Uint8Array(0))];
  const out = new Uint8Array(parts.reduce((n, p) => n + p.length, 0));
  let o = 0;
  for (const p of parts) { out.set(p, o); o += p.length; }
  return out;
}

export function base64Bytes(bytes) {
  let s = "";
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
  return btoa(s);
}

// ------------------------------------------------------------------ the model

export class MaskModel {
  constructor(width, height) {
    this.width = width;
    this.height = height;
    this.instances = new Map(); // id -> {id, kind: "poly"|"raster", polygons, bitmap}
    this.saved = new Map();
    this.history = null;
    this.listeners = new Set();
    this.revision = 0;
    this._composite = null;
    this._compositeRev = -1;
    this._layers = new Map(); // raster id -> {entry, canvas}
    this._paths = new Map(); // poly entry -> Path2D
    this._scratch = null;
    this.serverIds = null; // the stored mask's id map, for entries unchanged since
  }

  onChange(fn) { this.listeners.add(fn); return () => this.listeners.delete(fn); }

  _emit(kind) {
    this.revision += 1;
    for (const fn of this.listeners) fn(kind, this);
  }

  useHistory(history) { this.history = history; }

  _snapshot() { return new Map(this.instances); }

  _restore(snapshot, kind) {
    this.instances = new Map(snapshot);
    this._emit(kind);
  }

  /** Load the server's state (GET .../mask) and id map ({width, height, ids}). Instances
   * open as their (simplified) outlines, those with holes as rasters; until edited, an
   * instance keeps the stored pixels exactly (composite, raster copies, `keep` on save). */
  load(state, idsMap) {
    this.instances = new Map();
    this.serverIds = idsMap ? idsMap.ids : null;
    for (const inst of state.instances || []) {
      if (!inst.holes || !idsMap) {
        this.instances.set(inst.id, { id: inst.id, kind: "poly", polygons: inst.polygons.map((p) => p.map((q) => [q[0], q[1]])), bitmap: null });
      } else {
        const bitmap = new Uint8Array(this.width * this.height);
        for (let i = 0; i < bitmap.length; i++) if (idsMap.ids[i] === inst.id) bitmap[i] = 1;
        this.instances.set(inst.id, { id: inst.id, kind: "raster", polygons: [], bitmap });
      }
    }
    this.markSaved();
    this._emit("load");
  }

  markSaved() { this.saved = new Map(this.instances); }

  /** After a save: `saved` (the snapshot that was sent) is what the server stores, as the
   * id map `ids` (Uint8Array) says; unchanged entries rasterise from it exactly. */
  setSaved(saved, ids) { this.saved = saved; this.serverIds = ids; this.revision += 1; }

  _fromServer(e) {
    return this.serverIds && this.saved.get(e.id) === e ? this.serverIds : null;
  }

  get dirty() {
    if (this.saved.size !== this.instances.size) return true;
    for (const [id, e] of this.instances) if (this.saved.get(id) !== e) return true;
    return false;
  }

  /** One undoable edit: fn(instances Map) replaces entries. */
  edit(fn, { coalesce = null } = {}) {
    const before = this._snapshot();
    const result = fn(this.instances);
    if (this.history) this.history.record(this, before, this._snapshot(), { coalesce });
    this._emit("edit");
    return result;
  }

  ids() { return [...this.instances.keys()]; }

  get(id) { return this.instances.get(id) || null; }

  has(id) { return this.instances.has(id); }

  /** Whether instance `id` has any glass yet. */
  isEmpty(id) {
    const e = this.get(id);
    if (!e) return true;
    if (e.kind === "poly") return e.polygons.length === 0;
    return !e.bitmap.some((x) => x);
  }

  /** The smallest id not used by the mask nor in `taken` (1..254; 255 alone reads as a
   * binary mask on the server). */
  nextId(taken = []) {
    const used = new Set([...this.instances.keys(), ...taken]);
    for (let id = 1; id < MAX_ID; id++) if (!used.has(id)) return id;
    return null;
  }

  // ---------------------------------------------------------------- edits

  setEntry(id, entry) { this.instances.set(id, { id, ...entry }); }

  addPolygon(id, polygon) {
    this.edit((m) => {
      const e = m.get(id);
      if (!e || e.kind === "poly") {
        m.set(id, { id, kind: "poly", polygons: [...(e ? e.polygons : []), polygon], bitmap: null });
      } else {
        const bitmap = e.bitmap.slice();
        rasterizePolygons([polygon], this.width, this.height, bitmap, 1, this._scratchCanvas());
        m.set(id, { id, kind: "raster", polygons: [], bitmap });
      }
    });
  }

  addInstance(id, polygons = []) {
    this.edit((m) => { m.set(id, { id, kind: "poly", polygons, bitmap: null }); });
  }

  removeInstance(id) {
    if (!this.instances.has(id)) return;
    this.edit((m) => { m.delete(id); });
  }

  /** Replace polygon `poly` of `id` without recording (live drags); returns the entry. */
  setPolygonLive(id, poly, vertices) {
    const e = this.get(id);
    const polygons = e.polygons.slice();
    polygons[poly] = vertices;
    const next = { id, kind: "poly", polygons, bitmap: null };
    this.instances.set(id, next);
    this.revision += 1;
    return next;
  }

  /** Record a live change (from `before`, a snapshot) as one undo step. */
  commitLive(before, kind = "edit") {
    if (this.history) this.history.record(this, before, this._snapshot());
    this._emit(kind);
  }

  removeVertex(id, poly, index) {
    this.edit((m) => {
      const e = m.get(id);
      const polygons = e.polygons.map((p) => p.slice());
      polygons[poly].splice(index, 1);
      if (polygons[poly].length < 3) polygons.splice(poly, 1);
      m.set(id, { id, kind: "poly", polygons, bitmap: null });
    });
  }

  /** A raster copy of instance `id` (polygons rasterised) to paint on, not yet stored. */
  rasterCopy(id) {
    const e = this.get(id);
    const bitmap = new Uint8Array(this.width * this.height);
    const server = e ? this._fromServer(e) : null;
    if (e && e.kind === "raster") bitmap.set(e.bitmap);
    else if (server) { for (let i = 0; i < bitmap.length; i++) if (server[i] === e.id) bitmap[i] = 1; }
    else if (e) rasterizePolygons(e.polygons, this.width, this.height, bitmap, 1, this._scratchCanvas());
    return bitmap;
  }

  /** Paint a disc of radius r (pixels) at (u, v) into `bitmap` with value (1 or 0);
   * from (pu, pv) when given, along the segment. Returns the dirty box. */
  paint(bitmap, u, v, r, value, pu = null, pv = null) {
    const w = this.width, h = this.height;
    const from = pu === null ? [u, v] : [pu, pv];
    const len = Math.hypot(u - from[0], v - from[1]);
    const steps = Math.max(1, Math.ceil(len / Math.max(0.5, r / 2)));
    const rr = r * r;
    let box = null;
    for (let s = 0; s <= steps; s++) {
      const cu = from[0] + ((u - from[0]) * s) / steps, cv = from[1] + ((v - from[1]) * s) / steps;
      const x0 = Math.max(0, Math.floor(cu - r)), x1 = Math.min(w - 1, Math.ceil(cu + r));
      const y0 = Math.max(0, Math.floor(cv - r)), y1 = Math.min(h - 1, Math.ceil(cv + r));
      for (let y = y0; y <= y1; y++) {
        for (let x = x0; x <= x1; x++) {
          if ((x - cu) ** 2 + (y - cv) ** 2 <= rr) bitmap[y * w + x] = value;
        }
      }
      box = box ? [Math.min(box[0], x0), Math.min(box[1], y0), Math.max(box[2], x1 + 1), Math.max(box[3], y1 + 1)]
        : [x0, y0, x1 + 1, y1 + 1];
    }
    return box;
  }

  _scratchCanvas() {
    if (!this._scratch) this._scratch = new OffscreenCanvas(this.width + 4, this.height + 4);
    return this._scratch;
  }

  // ---------------------------------------------------------------- derived

  /** {width, height, ids: Uint8Array} of every instance, later ones over earlier. */
  composite() {
    if (this._composite && this._compositeRev === this.revision) return this._composite;
    const ids = new Uint8Array(this.width * this.height);
    for (const e of this.instances.values()) {
      if (e.kind === "raster") {
        const b = e.bitmap;
        for (let i = 0; i < b.length; i++) if (b[i]) ids[i] = e.id;
      } else if (this._fromServer(e)) { // unchanged since saved: the server's exact pixels
        const server = this.serverIds;
        for (let i = 0; i < server.length; i++) if (server[i] === e.id) ids[i] = e.id;
      } else if (e.polygons.length) {
        rasterizePolygons(e.polygons, this.width, this.height, ids, e.id, this._scratchCanvas());
      }
    }
    this._composite = { width: this.width, height: this.height, ids };
    this._compositeRev = this.revision;
    return this._composite;
  }

  /** [{mask_id, pixel_count, bbox}] of the composite (the sample detail's form). */
  stats() {
    const { ids } = this.composite();
    const w = this.width;
    const acc = new Map();
    for (let i = 0; i < ids.length; i++) {
      const id = ids[i];
      if (!id) continue;
      const x = i % w, y = (i - x) / w;
      let a = acc.get(id);
      if (!a) { a = { mask_id: id, pixel_count: 0, bbox: [x, y, x + 1, y + 1] }; acc.set(id, a); }
      a.pixel_count += 1;
      a.bbox[0] = Math.min(a.bbox[0], x); a.bbox[1] = Math.min(a.bbox[1], y);
      a.bbox[2] = Math.max(a.bbox[2], x + 1); a.bbox[3] = Math.max(a.bbox[3], y + 1);
    }
    return [...acc.values()].sort((a, b) => a.mask_id - b.mask_id);
  }

  /** The PUT body (without version): polygons when every instance is one (instances
   * unchanged since loaded or saved as `keep`: their stored pixels stay exactly), else a
   * PNG of the composite. */
  async requestBody() {
    const all = [...this.instances.values()];
    if (all.every((e) => e.kind === "poly")) {
      const keep = all.filter((e) => this._fromServer(e)).map((e) => e.id);
      const instances = all.filter((e) => !this._fromServer(e) && e.polygons.length)
        .map((e) => ({ id: e.id, polygons: e.polygons.map((p) => p.map((q) => [q[0], q[1]])) }));
      return keep.length ? { keep, instances } : { instances };
    }
    const png = await encodeGreyPng(this.width, this.height, this.composite().ids);
    return { png: base64Bytes(png) };
  }

  // ---------------------------------------------------------------- drawing

  _path(entry) {
    let p = this._paths.get(entry);
    if (!p) {
      p = new Path2D();
      for (const poly of entry.polygons) {
        poly.forEach((q, i) => (i ? p.lineTo(q[0] + 0.5, q[1] + 0.5) : p.moveTo(q[0] + 0.5, q[1] + 0.5)));
        p.closePath();
      }
      if (this._paths.size > 400) this._paths.clear();
      this._paths.set(entry, p);
    }
    return p;
  }

  _rasterCanvas(entry) {
    const hit = this._layers.get(entry.id);
    if (hit && hit.entry === entry && !hit.stale) return hit.canvas;
    const canvas = hit ? hit.canvas : new OffscreenCanvas(this.width, this.height);
    const img = new ImageData(this.width, this.height);
    const [r, g, b] = instanceColor(entry.id);
    const bm = entry.bitmap;
    for (let i = 0; i < bm.length; i++) {
      if (!bm[i]) continue;
      const o = 4 * i;
      img.data[o] = r; img.data[o + 1] = g; img.data[o + 2] = b; img.data[o + 3] = 255;
    }
    canvas.getContext("2d").putImageData(img, 0, 0);
    this._layers.set(entry.id, { entry, canvas, stale: false });
    return canvas;
  }

  /** Update the colour layer of a raster being painted (bitmap changed in `box`). */
  refreshRaster(id, bitmap, box) {
    let hit = this._layers.get(id);
    if (!hit) {
      hit = { entry: null, canvas: new OffscreenCanvas(this.width, this.height), stale: false };
      this._layers.set(id, hit);
      box = [0, 0, this.width, this.height];
    }
    const [x0, y0, x1, y1] = box;
    const w = x1 - x0, h = y1 - y0;
    if (w <= 0 || h <= 0) return;
    const img = new ImageData(w, h);
    const [r, g, b] = instanceColor(id);
    for (let y = 0; y < h; y++) {
      for (let x = 0; x < w; x++) {
        if (!bitmap[(y + y0) * this.width + x + x0]) continue;
        const o = 4 * (y * w + x);
        img.data[o] = r; img.data[o + 1] = g; img.data[o + 2] = b; img.data[o + 3] = 255;
      }
    }
    hit.canvas.getContext("2d").putImageData(img, x0, y0);
    hit.stale = true; // rebuilt from the stored entry unless the stroke is kept
  }

  /** Draw the overlay in image space (ctx transformed so pixel u spans [u, u + 1]).
   * live: {id, bitmap} of a stroke in progress (drawn instead of the stored entry). */
  draw(ctx, { opacity, selectedId, scale, live = null }) {
    for (const e of this.instances.values()) {
      if (live && live.id === e.id) continue;
      ctx.globalAlpha = opacity;
      if (e.kind === "raster") {
        ctx.drawImage(this._rasterCanvas(e), 0, 0);
      } else if (e.polygons.length) {
        ctx.fillStyle = cssColor(e.id);
        ctx.fill(this._path(e), "nonzero");
      }
    }
    if (live) {
      ctx.globalAlpha = opacity;
      const hit = this._layers.get(live.id);
      if (hit) ctx.drawImage(hit.canvas, 0, 0);
    }
    const sel = selectedId !== null ? this.get(selectedId) : null;
    ctx.globalAlpha = 1;
    if (sel && sel.kind === "poly" && sel.polygons.length) {
      ctx.lineWidth = 2 / scale;
      ctx.strokeStyle = "rgba(0,0,0,0.8)";
      ctx.stroke(this._path(sel));
      ctx.lineWidth = 1 / scale;
      ctx.strokeStyle = "#ffffff";
      ctx.stroke(this._path(sel));
    }
  }
}
