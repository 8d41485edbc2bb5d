// Instance colours: the same golden-ratio hues as glassrecon_core.colormap.instance_colors
// (so the pages agree with the server's overlay PNGs), and the instance overlay layers.

function hsvToRgb(h180, s255, v255) {
  // OpenCV's 8-bit HSV -> RGB (H in 0..180).
  const s = s255 / 255, v = v255 / 255;
  let h = (h180 * 2) / 60;
  const i = Math.floor(h) % 6;
  h -= Math.floor(h);
  const p = v * (1 - s), q = v * (1 - s * h), t = v * (1 - s * (1 - h));
  const [r, g, b] = [[v, t, p], [q, v, p], [p, v, t], [p, q, v], [t, p, v], [v, p, q]][i];
  return [Math.round(r * 255), Math.round(g * 255), Math.round(b * 255)];
}

/** [r, g, b] 0..255 of instance `id` (1..K). */
export function instanceColor(id) {
  const hue = (id * 0.618033988749895) % 1.0;
  return hsvToRgb(Math.floor(hue * 180), 200, 255);
}

export function cssColor(id, alpha = 1) {
  const [r, g, b] = instanceColor(id);
  return alpha >= 1 ? `rgb(${r}, ${g}, ${b})` : `rgba(${r}, ${g}, ${b}, ${alpha})`;
}

/**
 * Canvases of the instance mask: `fill` (every instance in its colour, opaque; draw it
 * with globalAlpha = opacity) and `edges[id]` (the 1-pixel outline of each instance).
 */
export function overlayLayers(mask) {
  const { width: w, height: h, ids } = mask;
  const fill = new OffscreenCanvas(w, h);
  const img = new ImageData(w, h);
  const lut = new Map();
  const edgeData = new Map();
  for (let i = 0; i < w * h; i++) {
    const id = ids[i];
    if (!id) continue;
    let c = lut.get(id);
    if (!c) { c = instanceColor(id); lut.set(id, c); }
    const o = 4 * i;
    img.data[o] = c[0]; img.data[o + 1] = c[1]; img.data[o + 2] = c[2]; img.data[o + 3] = 255;
    const x = i % w, y = (i - x) / w;
    const edge = x === 0 || y === 0 || x === w - 1 || y === h - 1
      || ids[i - 1] !== id || ids[i + 1] !== id || ids[i - w] !== id || ids[i + w] !== id;
    if (edge) {
      let e = edgeData.get(id);
      if (!e) { e = new ImageData(w, h); edgeData.set(id, e); }
      e.data[o] = 255; e.data[o + 1] = 255; e.data[o + 2] = 255; e.data[o + 3] = 255;
    }
  }
  fill.getContext("2d").putImageData(img, 0, 0);
  const edges = {};
  for (const [id, data] of edgeData) {
    const c = new OffscreenCanvas(w, h);
    c.getContext("2d").putImageData(data, 0, 0);
    edges[id] = c;
  }
  return { fill, edges };
}
