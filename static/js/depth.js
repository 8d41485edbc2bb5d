// Per-pixel data of a sample for the pages: sensor depth in meters (for the value under
// the cursor and for snapping) and glass instance ids (for snapping and auto-selection).
//
// Sensor depth comes, in order of preference, from
//   1. `urls.sensor_depth` of GET /api/samples/{stem}: the stored uint16 PNG (meters =
//      value / depth_scale, from the `X-Depth-Scale` header or the sample's depth_scale);
//   2. the colour-mapped /depth/raw.png inverted through the TURBO colour bar
//      (/api/colorbar.png) and its X-Value-Min/Max headers: validity is exact (invalid
//      pixels are black), the value is quantised to 1/255 of the range and clipped to it.

import { api, sampleUrl } from "./api.js";
import { decodePng } from "./png.js";

export class DepthField {
  /**
   * values: Float32Array (H*W) meters, 0 = no reading. exact: false when recovered from
   * the colour image (then `step` is the quantisation step, meters, and values at the
   * range ends may be clipped).
   */
  constructor(width, height, values, { exact, step = 0, lo = 0, hi = 0 }) {
    this.width = width;
    this.height = height;
    this.values = values;
    this.exact = exact;
    this.step = step;
    this.lo = lo;
    this.hi = hi;
  }

  at(u, v) {
    if (u < 0 || v < 0 || u >= this.width || v >= this.height) return 0;
    return this.values[v * this.width + u];
  }

  valid(u, v) {
    const d = this.at(u, v);
    return d > 0.01 && d < 100;
  }

  /** Text for the status bar: "2.497 m", "≈2.50 m", "no reading". */
  describe(u, v) {
    const d = this.at(u, v);
    if (!(d > 0)) return "no reading";
    if (this.exact) return `${d.toFixed(3)} m`;
    const idx = Math.round(((d - this.lo) / (this.hi - this.lo)) * 255);
    if (idx <= 0) return `≤ ${this.lo.toFixed(2)} m`;
    if (idx >= 255) return `≥ ${this.hi.toFixed(2)} m`;
    return `≈ ${d.toFixed(2)} m`;
  }
}

let turboPromise = null;
/** The 256 colours of the depth colour map, low end first: Map(rgb24 -> index). */
export function turboLut() {
  if (!turboPromise) {
    turboPromise = (async () => {
      const resp = await api("/api/colorbar.png?length=256&thickness=1", { raw: true });
      const png = await decodePng(await resp.arrayBuffer());
      const colors = [];
      for (let i = 0; i < png.width; i++) {
        const o = i * png.channels;
        colors.push([png.data[o], png.data[o + 1], png.data[o + 2]]);
      }
      const map = new Map();
      colors.forEach(([r, g, b], i) => { if (!map.has((r << 16) | (g << 8) | b)) map.set((r << 16) | (g << 8) | b, i); });
      return { colors, map };
    })();
  }
  return turboPromise;
}

function nearestIndex(colors, r, g, b) {
  let best = 0, bestD = Infinity;
  for (let i = 0; i < colors.length; i++) {
    const c = colors[i];
    const d = (c[0] - r) ** 2 + (c[1] - g) ** 2 + (c[2] - b) ** 2;
    if (d < bestD) { bestD = d; best = i; }
  }
  return best;
}

async function exactDepth(url, detail) {
  const resp = await api(url, { raw: true });
  const png = await decodePng(await resp.arrayBuffer());
  if (png.channels !== 1) throw new Error("sensor depth PNG is not single-channel");
  const header = parseFloat(resp.headers.get("X-Depth-Scale") || "");
  const scale = header > 0 ? header : detail.depth_scale;
  const n = png.width * png.height;
  const out = new Float32Array(n);
  for (let i = 0; i < n; i++) out[i] = png.data[i] / scale;
  return new DepthField(png.width, png.height, out, { exact: true });
}

export async function depthFromColours(url) {
  const [resp, lut] = await Promise.all([api(url, { raw: true }), turboLut()]);
  const lo = parseFloat(resp.headers.get("X-Value-Min"));
  const hi = parseFloat(resp.headers.get("X-Value-Max"));
  if (!(hi > lo)) throw new Error("raw depth image without X-Value-Min/Max headers");
  const png = await decodePng(await resp.arrayBuffer());
  const n = png.width * png.height;
  const out = new Float32Array(n);
  const cache = new Map(lut.map);
  const ch = png.channels;
  const step = (hi - lo) / 255;
  for (let i = 0; i < n; i++) {
    const r = png.data[i * ch], g = png.data[i * ch + 1], b = png.data[i * ch + 2];
    if (r === 0 && g === 0 && b === 0) continue; // invalid
    const key = (r << 16) | (g << 8) | b;
    let idx = cache.get(key);
    if (idx === undefined) { idx = nearestIndex(lut.colors, r, g, b); cache.set(key, idx); }
    out[i] = lo + idx * step;
  }
  return new DepthField(png.width, png.height, out, { exact: false, step, lo, hi });
}

/** The sample's sensor depth (see the module comment). detail: GET /api/samples/{stem}. */
export async function loadSensorDepth(detail) {
  const urls = detail.urls || {};
  if (urls.sensor_depth) {
    try {
      return await exactDepth(urls.sensor_depth, detail);
    } catch (err) {
      console.warn("exact sensor depth unavailable, using the colour image", err);
    }
  }
  return depthFromColours(urls.depth_raw || sampleUrl(detail.stem, "/depth/raw.png"));
}

/** Instance ids per pixel: {width, height, ids: Uint8Array|Uint16Array} (0 = not glass). */
export async function loadMaskIds(detail) {
  const url = (detail.urls && detail.urls.mask) || sampleUrl(detail.stem, "/mask.png");
  const resp = await api(url + (url.includes("?") ? "&" : "?") + "style=ids", { raw: true });
  const png = await decodePng(await resp.arrayBuffer());
  const n = png.width * png.height;
  let ids = png.data;
  if (png.channels !== 1) {
    ids = new Uint8Array(n);
    for (let i = 0; i < n; i++) ids[i] = png.data[i * png.channels];
  }
  return { width: png.width, height: png.height, ids };
}

// ------------------------------------------------------------------ geometry helpers

/**
 * Snap a click to the nearest pixel with valid sensor depth that is not glass, within
 * `radius` pixels (Euclidean). Returns {u, v, distance} or null when none is in reach.
 */
export function snapPoint(u, v, depth, mask, radius) {
  const w = depth.width, h = depth.height;
  const ok = (x, y) => x >= 0 && y >= 0 && x < w && y < h && depth.valid(x, y)
    && mask.ids[y * w + x] === 0;
  if (ok(u, v)) return { u, v, distance: 0 };
  let best = null;
  for (let dy = -radius; dy <= radius; dy++) {
    for (let dx = -radius; dx <= radius; dx++) {
      const d2 = dx * dx + dy * dy;
      if (d2 > radius * radius || (best && d2 >= best.d2)) continue;
      if (ok(u + dx, v + dy)) best = { u: u + dx, v: v + dy, d2 };
    }
  }
  return best ? { u: best.u, v: best.v, distance: Math.sqrt(best.d2) } : null;
}

/**
 * Instances whose surrounding ring (mask pixels within `radius`) contains (u, v), nearest
 * first: [{id, distance}] (distance 0 = inside the instance).
 */
export function instancesNear(u, v, mask, radius) {
  const w = mask.width, h = mask.height;
  const best = new Map();
  for (let dy = -radius; dy <= radius; dy++) {
    const y = v + dy;
    if (y < 0 || y >= h) continue;
    for (let dx = -radius; dx <= radius; dx++) {
      const x = u + dx;
      if (x < 0 || x >= w) continue;
      const id = mask.ids[y * w + x];
      if (!id) continue;
      const d2 = dx * dx + dy * dy;
      if (d2 > radius * radius) continue;
      if (!best.has(id) || best.get(id) > d2) best.set(id, d2);
    }
  }
  return [...best.entries()].map(([id, d2]) => ({ id, distance: Math.sqrt(d2) }))
    .sort((a, b) => a.distance - b.distance || a.id - b.id);
}
