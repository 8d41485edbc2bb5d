// Navigation page: the sequence's occupancy maps (raw vs corrected depth) and the
// planned paths, side by side. Data: GET /api/nav; images: /api/nav/<map>/<file>.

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
  if (plan) {
    row(dl, "start → goal", `(${fmt(plan.start_xy[0])}, ${fmt(plan.start_xy[1])}) → (${fmt(plan.goal_xy[0])}, ${fmt(plan.goal_xy[1])})`);
    row(dl, "robot radius", `${fmt(plan.radius_m)} m, unknown ${plan.unknown}`);
    if (!plan.found && plan.reason) row(dl, "why", plan.reason);
  }
  const files = el("div", { className: "files" });
  for (const [name, url] of Object.entries(m.files)) files.append(el("a", { href: url, textContent: name, download: "" }));
  return el("section", { className: "nav-card", ariaLabel: m.name }, head, wrap, dl, files);
}

async function main() {
  try {
    await initHeader();
    const data = await api("/api/nav");
    $("sequence-name").textContent = data.sequence;
    const box = $("maps");
    box.replaceChildren(...data.maps.map(card));
    $("empty").hidden = data.maps.length > 0;
    document.body.dataset.ready = "true";
  } catch (err) {
    showError(err);
    document.body.dataset.ready = "error";
  }
}

main();
