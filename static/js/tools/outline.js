// "Outline -> points" (F): a polygon pane's frame points from its outline, spaced evenly
// along it (arc length), each pushed outward (along the edge's normal) onto the first pixel
// outside the glass with valid sensor depth, none within `minGapPx` of another. The page
// REPLACES the pane's points with them (one undo step; mask_tools.js outlineToPoints).

/** Closed polygon [[u, v], ...] -> evenly spaced samples {p: [u, v], n: [nu, nv]} (outward unit normals). */
export function outlineSamples(poly, count) {
  const m = poly.length;
  const cu = poly.reduce((s, p) => s + p[0], 0) / m, cv = poly.reduce((s, p) => s + p[1], 0) / m;
  const edges = poly.map((a, i) => {
    const b = poly[(i + 1) % m];
    return { a, b, len: Math.hypot(b[0] - a[0], b[1] - a[1]) };
  });
  const total = edges.reduce((s, e) => s + e.len, 0);
  if (!(total > 0)) return [];
  const out = [];
  let k = 0, start = 0;
  for (let i = 0; i < count; i++) {
    const at = (i + 0.5) * total / count;
    while (k < m - 1 && start + edges[k].len < at) { start += edges[k].len; k += 1; }
    const { a, b, len } = edges[k];
    const t = len ? (at - start) / len : 0;
    const p = [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
    let n = len ? [(b[1] - a[1]) / len, -(b[0] - a[0]) / len] : [0, 0];
    if (n[0] * (p[0] - cu) + n[1] * (p[1] - cv) < 0) n = [-n[0], -n[1]];
    out.push({ p, n });
  }
  return out;
}

/**
 * The frame points of a polygon: ok(u, v) says whether a pixel is a valid frame pixel (outside
 * the glass, valid depth); snap(u, v) is the fallback ({u, v} or null). Returns [[u, v], ...]
 * (integer pixels), at most maxPoints, pairwise at least minGapPx apart.
 */
export function outlinePoints(poly, { ok, snap, width, height, maxPoints = 12, minGapPx = 10, pushPx = 12 }) {
  const total = poly.reduce((s, a, i) => {
    const b = poly[(i + 1) % poly.length];
    return s + Math.hypot(b[0] - a[0], b[1] - a[1]);
  }, 0);
  const count = Math.max(3, Math.min(maxPoints, Math.floor(total / (2 * minGapPx))));
  const clampU = (u) => Math.max(0, Math.min(width - 1, u)), clampV = (v) => Math.max(0, Math.min(height - 1, v));
  const points = [];
  for (const { p, n } of outlineSamples(poly, count)) {
    let found = null;
    for (let t = 0; t <= pushPx && !found; t += 0.5) {
      const u = Math.round(p[0] + n[0] * t), v = Math.round(p[1] + n[1] * t);
      if (u >= 0 && v >= 0 && u < width && v < height && ok(u, v)) found = [u, v];
    }
    if (!found) {
      const s = snap(clampU(Math.round(p[0])), clampV(Math.round(p[1])));
      if (s) found = [s.u, s.v];
    }
    if (found && points.every((q) => Math.hypot(q[0] - found[0], q[1] - found[1]) >= minGapPx)) points.push(found);
  }
  return points;
}
