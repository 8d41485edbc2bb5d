// Navigation page: the sequence's occupancy maps (raw vs corrected depth) and the
// planned paths, side by side; the per-pixel uncertainty of the corrected depth (a frame
// picker, two colour maps with their bars in meters) and the per-frame report of
// correct --temporal (an SVG plot). Data: GET /api/nav; images: /api/nav/<map>/<file>,
// /api/nav/frames/<stem>/depth.png|uncertainty.png.

import { api, initHeader, showError } from "./api.js";

const $ = (id) => document.getElementById(id);

function fmt(v, digits = 2) {
  return typeof v === "number" && Number.isFinite(v) ? v.toFixed(digits) : "–";
}

function el(tag, props = {}, ...children) {
  const e = document.createElement(tag);
  Object.assign(e, props);
  for (const c of children) e.append(c);
  return e;
}

function row(dl, term, value) {
  dl.append(el("dt", { textContent: term }), el("dd", { textContent: value }));
}

/** A round length in meters for a scale bar of about `target` CSS px at `pxPerM`. */
export function niceLength(pxPerM, target = 110) {
  const want = target / pxPerM;
  let best = 0.1;
  for (const mag of [0.1, 1, 10, 100]) {
    for (const k of [1, 2, 5]) {
      if (Math.abs(Math.log((k * mag) / want)) < Math.abs(Math.log(best / want))) best = k * mag;
    }
  }
  return best;
}

/** A metre scale bar over the bottom-left corner of the map image: the map is
 * `widthM` meters wide (size x resolution; the image has no side margins), so it stays
 * right at any displayed size. */
function scaleBar(img, widthM) {
  const label = el("span", { className: "scale-label" });
  const line = el("span", { className: "scale-line" });
  const bar = el("div", { className: "scale-bar", title: "map scale" }, line, label);
  const update = () => {
    const w = img.clientWidth;
    if (!w) return;
    const pxPerM = w / widthM;
    const len = niceLength(pxPerM);
    line.style.width = `${(len * pxPerM).toFixed(1)}px`;
    label.textContent = `${len >= 1 ? len.toFixed(0) : len.toFixed(1)} m`;
    bar.dataset.meters = String(len);
    bar.dataset.pxPerMeter = pxPerM.toFixed(3);
  };
  new ResizeObserver(update).observe(img);
  img.addEventListener("load", update);
  return bar;
}

const TITLES = { raw: "Raw sensor depth", corrected: "Corrected depth" };

function card(m) {
  const plan = m.plan;
  const length = el("span", { className: "length" });
  if (!plan) length.textContent = "no plan yet";
  else if (plan.found) length.textContent = `path ${fmt(plan.length_m)} m`;
  else { length.textContent = "no path"; length.classList.add("none"); }
  const head = el("header", {}, el("h2", { textContent: TITLES[m.name] || m.name }), length);
  const img = el("img", { alt: `${m.name} occupancy map${plan ? " with its path" : ""}`, loading: "lazy" });
  if (m.image) img.src = m.image + "?t=" + Date.now();
  const wrap = el("div", { className: "map-wrap" }, img);
  if (m.size && m.resolution_m) wrap.append(scaleBar(img, m.size[0] * m.resolution_m));
  const dl = el("dl");
  if (m.size) row(dl, "grid", `${m.size[0]} × ${m.size[1]} cells at ${fmt(m.resolution_m, 3)} m`);
  if (m.band_m) row(dl, "height band", `${fmt(m.band_m[0])} – ${fmt(m.band_m[1])} m`);
  if (m.frames != null) row(dl, "frames fused", String(m.frames));
  if (m.cells) row(dl, "cells", `${m.cells.occupied} occupied · ${m.cells.free} free · ${m.cells.unknown} unknown`);
  if (m.cells && m.cells.unknown_uncertain) {
    row(dl, "unknown (uncertain)", `${m.cells.unknown_uncertain} cells seen only by depth over the uncertainty cut`);
  }
  if (plan) {
    row(dl, "start → goal", `(${fmt(plan.start_xy[0])}, ${fmt(plan.start_xy[1])}) → (${fmt(plan.goal_xy[0])}, ${fmt(plan.goal_xy[1])})`);
    row(dl, "robot radius", `${fmt(plan.radius_m)} m, unknown ${plan.unknown}`);
    if (!plan.found && plan.reason) row(dl, "why", plan.reason);
  }
  const files = el("div", { className: "files" });
  for (const [name, url] of Object.entries(m.files)) files.append(el("a", { href: url, textContent: name, download: "" }));
  return el("section", { className: "nav-card", ariaLabel: m.name }, head, wrap, dl, files);
}

// ------------------------------------------------------------------ uncertainty

/** The frame picker and the two colour maps of frame i. */
function showUncertainty(u, temporal) {
  const box = $("uncertainty");
  box.hidden = false;
  const slider = $("frame-slider");
  slider.max = String(u.frames.length - 1);
  $("depth-max").textContent = `${fmt(u.depth_max_m, 1)} m`;
  $("sigma-max").textContent = `≥ ${fmt(u.sigma_max_m)} m`;
  $("cut-label").textContent = `map cut ${fmt(u.cut_m)} m`;
  const cutAt = Math.min(100, Math.max(0, (100 * u.cut_m) / u.sigma_max_m));
  $("cut-mark").style.left = `${cutAt.toFixed(1)}%`;
  $("cut-label").style.left = `${cutAt.toFixed(1)}%`;
  const byStem = new Map((temporal ? temporal.frames : []).map((f) => [f.stem, f]));
  const select = (i) => {
    const k = Math.max(0, Math.min(u.frames.length - 1, i));
    const f = u.frames[k];
    slider.value = String(k);
    $("frame-depth").src = f.depth;
    $("frame-sigma").src = f.uncertainty;
    const rep = byStem.get(f.stem);
    let extra = "";
    if (rep) {
      extra = ` · consistency ${fmt(rep.consistency)}`;
      if (rep.refit) extra += " · re-fitted";
      if (rep.pixels_replaced) extra += ` · ${rep.pixels_replaced} px replaced`;
    }
    $("frame-name").textContent = `${f.stem} (${k + 1} of ${u.frames.length})${extra}`;
    box.dataset.frame = f.stem;
    document.querySelectorAll(".temporal-plot .sel").forEach((n) => n.classList.remove("sel"));
    document.querySelectorAll(`.temporal-plot [data-stem="${CSS.escape(f.stem)}"]`).forEach((n) => n.classList.add("sel"));
  };
  slider.addEventListener("input", () => select(Number(slider.value)));
  $("frame-prev").addEventListener("click", () => select(Number(slider.value) - 1));
  $("frame-next").addEventListener("click", () => select(Number(slider.value) + 1));
  select(0);
  return (stem) => {
    const k = u.frames.findIndex((f) => f.stem === stem);
    if (k >= 0) select(k);
  };
}

// ------------------------------------------------------------------ temporal report plot

const SVG = "http://www.w3.org/2000/svg";

function svg(tag, attrs = {}, ...children) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  for (const c of children) e.append(c);
  return e;
}

function extent(values, pad = 0.05) {
  const v = values.filter((x) => typeof x === "number" && Number.isFinite(x));
  if (!v.length) return [0, 1];
  let lo = Math.min(...v);
  let hi = Math.max(...v);
  if (hi - lo < 1e-9) { lo -= 0.5 * (Math.abs(lo) || 1) * 0.1; hi += 0.5 * (Math.abs(hi) || 1) * 0.1; }
  const p = (hi - lo) * pad;
  return [lo - p, hi + p];
}

/** Three panels over the frames (scale, shift, consistency), re-fitted frames shaded,
 * replaced pixels as bars under the consistency, frames corrected alone hollow. */
export function temporalPlot(report, onPick) {
  const frames = report.frames;
  const W = 960;
  const left = 64;
  const right = 12;
  const panelH = 92;
  const gap = 16;
  const top = 18;
  const series = [
    { key: "scale", label: "scale", range: extent(frames.map((f) => f.scale)), digits: 3 },
    { key: "shift", label: "shift (m)", range: extent(frames.map((f) => f.shift)), digits: 3 },
    { key: "consistency", label: "consistency", range: [0, 1], digits: 1 },
  ];
  const H = top + series.length * (panelH + gap) + 22;
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", class: "tplot",
                            "aria-label": `per-frame scale, shift and consistency of ${frames.length} frames` });
  const n = frames.length;
  const step = (W - left - right) / Math.max(n, 1);
  const x = (i) => left + (i + 0.5) * step;
  const maxRep = Math.max(1, ...frames.map((f) => f.pixels_replaced || 0));
  // re-fitted frames: a band across every panel
  frames.forEach((f, i) => {
    if (f.refit) {
      root.append(svg("rect", { x: left + i * step, y: top - 16, width: step, height: series.length * (panelH + gap) - gap + 16,
                                class: "refit", "data-stem": f.stem }));
    }
  });
  series.forEach((s, k) => {
    const y0 = top + k * (panelH + gap);
    const [lo, hi] = s.range;
    const y = (v) => y0 + panelH - ((v - lo) / (hi - lo)) * panelH;
    root.append(svg("rect", { x: left, y: y0, width: W - left - right, height: panelH, class: "frame" }));
    root.append(svg("text", { x: left - 6, y: y0 + 10, class: "tick", "text-anchor": "end" }, document.createTextNode(hi.toFixed(s.digits))));
    root.append(svg("text", { x: left - 6, y: y0 + panelH, class: "tick", "text-anchor": "end" }, document.createTextNode(lo.toFixed(s.digits))));
    root.append(svg("text", { x: left, y: y0 - 4, class: "plabel" }, document.createTextNode(s.label)));
    if (s.key === "consistency") {
      frames.forEach((f, i) => {
        if (f.pixels_replaced) {
          const h = (f.pixels_replaced / maxRep) * panelH * 0.45;
          root.append(svg("rect", { x: x(i) - step * 0.3, y: y0 + panelH - h, width: step * 0.6, height: h,
                                    class: "replaced", "data-stem": f.stem }));
        }
      });
    }
    const pts = frames.map((f, i) => [i, f[s.key]]).filter(([, v]) => typeof v === "number" && Number.isFinite(v));
    if (pts.length > 1) {
      root.append(svg("polyline", { class: `line line-${s.key}`, points: pts.map(([i, v]) => `${x(i).toFixed(1)},${y(v).toFixed(1)}`).join(" ") }));
    }
    for (const [i, v] of pts) {
      const f = frames[i];
      const dot = svg("circle", { cx: x(i).toFixed(1), cy: y(v).toFixed(1), r: 3.2,
                                  class: `dot${f.refit ? " dot-refit" : ""}${f.alone ? " dot-alone" : ""}`, "data-stem": f.stem });
      const what = [`${f.stem}`, `scale ${fmt(f.scale, 3)}`, `shift ${fmt(f.shift, 3)} m`, `consistency ${fmt(f.consistency)}`];
      if (f.refit) what.push("re-fitted");
      if (f.pixels_replaced) what.push(`${f.pixels_replaced} px replaced`);
      if (f.alone) what.push(`alone${f.reason ? `: ${f.reason}` : ""}`);
      dot.append(svg("title", {}, document.createTextNode(what.join(" · "))));
      dot.addEventListener("click", () => onPick(f.stem));
      root.append(dot);
    }
  });
  // frame axis
  const yAxis = top + series.length * (panelH + gap) - gap + 16;
  const every = Math.max(1, Math.ceil(n / 12));
  frames.forEach((f, i) => {
    if (i % every === 0 || i === n - 1) {
      root.append(svg("text", { x: x(i).toFixed(1), y: yAxis, class: "tick", "text-anchor": "middle" }, document.createTextNode(String(i))));
    }
  });
  root.append(svg("text", { x: left - 6, y: yAxis, class: "tick", "text-anchor": "end" }, document.createTextNode("frame")));
  return root;
}

function showTemporal(report, onPick) {
  $("temporal").hidden = false;
  const refit = report.frames.filter((f) => f.refit).length;
  const replaced = report.frames.reduce((a, f) => a + (f.pixels_replaced || 0), 0);
  const alone = report.frames.filter((f) => f.alone).length;
  $("temporal-what").textContent = `correct --temporal${report.mode ? `=${report.mode}` : ""}`
    + `${report.method ? ` --method ${report.method}` : ""}: ${report.frames.length} frames, `
    + `${refit} re-fitted, ${replaced} pixels replaced from the fused scene, ${alone} corrected alone. `
    + "Click a point to show that frame above.";
  $("temporal-plot").replaceChildren(temporalPlot(report, onPick));
}

async function main() {
  try {
    await initHeader();
    const data = await api("/api/nav");
    $("sequence-name").textContent = data.sequence;
    const box = $("maps");
    box.replaceChildren(...data.maps.map(card));
    $("empty").hidden = data.maps.length > 0;
    let pick = () => {};
    if (data.uncertainty && data.uncertainty.frames.length) pick = showUncertainty(data.uncertainty, data.temporal);
    if (data.temporal && data.temporal.frames.length) {
      showTemporal(data.temporal, (stem) => { pick(stem); $("uncertainty").scrollIntoView({ block: "nearest" }); });
      // open on a frame the report flags: re-fitted first, else one with pixels replaced
      const first = data.temporal.frames.find((f) => f.refit) || data.temporal.frames.find((f) => f.pixels_replaced > 0);
      if (data.uncertainty) pick(first ? first.stem : data.uncertainty.frames[0].stem);
    }
    document.body.dataset.ready = "true";
  } catch (err) {
    showError(err);
    document.body.dataset.ready = "error";
  }
}

main();
