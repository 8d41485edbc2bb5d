// Colour bar of the depth images, labelled in the unit the server used (meters for
// sensor depth and ground truth). The range comes from the X-Value-Min / X-Value-Max /
// X-Value-Unit headers of the depth PNG; the colours from the server's colour map.

import { turboLut } from "./depth.js";

function niceStep(span, ticks) {
  // the 1-2-5 step closest (in ratio) to span / ticks
  const raw = span / Math.max(1, ticks);
  const mag = 10 ** Math.floor(Math.log10(raw));
  let best = mag;
  for (const m of [1, 2, 5, 10]) {
    if (Math.abs(Math.log(m * mag / raw)) < Math.abs(Math.log(best / raw))) best = m * mag;
  }
  return best;
}

function fmt(x, step) {
  const digits = Math.max(0, Math.min(4, -Math.floor(Math.log10(step) + 1e-9)));
  return x.toFixed(digits);
}

/**
 * Draw into `canvas` (CSS size taken from its box): gradient and ticks.
 * range: {lo, hi, unit}; invert: true when low values are red (disparity).
 */
export async function drawColorbar(canvas, range, { invert = false } = {}) {
  const lut = await turboLut();
  const dpr = window.devicePixelRatio || 1;
  const cssW = canvas.clientWidth || 260, cssH = canvas.clientHeight || 40;
  canvas.width = Math.round(cssW * dpr);
  canvas.height = Math.round(cssH * dpr);
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, cssW, cssH);
  const pad = 14, barH = 12, top = 2;
  const barW = cssW - 2 * pad;
  for (let x = 0; x < barW; x++) {
    let i = Math.round((x / Math.max(1, barW - 1)) * 255);
    if (invert) i = 255 - i;
    const [r, g, b] = lut.colors[i];
    ctx.fillStyle = `rgb(${r},${g},${b})`;
    ctx.fillRect(pad + x, top, 1.5, barH);
  }
  ctx.strokeStyle = "rgba(255,255,255,0.5)";
  ctx.lineWidth = 1;
  ctx.strokeRect(pad - 0.5, top - 0.5, barW + 1, barH + 1);

  const { lo, hi, unit } = range;
  const step = niceStep(hi - lo, Math.max(3, Math.floor(barW / 45)));
  ctx.fillStyle = "#e6e9ee";
  ctx.strokeStyle = "#e6e9ee";
  ctx.font = "12px system-ui, sans-serif";
  ctx.textAlign = "center";
  ctx.textBaseline = "top";
  const first = Math.ceil(lo / step) * step;
  const label = unit === "m" ? " m" : "";
  for (let t = first; t <= hi + step * 1e-6; t += step) {
    const x = pad + ((t - lo) / (hi - lo)) * barW;
    ctx.beginPath();
    ctx.moveTo(x, top + barH);
    ctx.lineTo(x, top + barH + 4);
    ctx.stroke();
    ctx.fillText(fmt(t, step), x, top + barH + 5);
  }
  canvas.title = `colour range ${lo.toFixed(3)} – ${hi.toFixed(3)}${label}`
    + (invert ? " (inverted: near is red)" : "") + "; values outside are clipped, black = no value";
  canvas.setAttribute("aria-label", canvas.title);
  return { lo, hi, unit, label };
}

/** {lo, hi, unit} from a depth PNG response's headers, or null. */
export function rangeFromHeaders(resp) {
  const lo = parseFloat(resp.headers.get("X-Value-Min"));
  const hi = parseFloat(resp.headers.get("X-Value-Max"));
  if (!Number.isFinite(lo) || !Number.isFinite(hi) || !(hi > lo)) return null;
  return { lo, hi, unit: resp.headers.get("X-Value-Unit") || "m" };
}
