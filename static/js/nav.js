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
  return el("section", { className: "nav-card", ariaLabel: m.name }, head, img, dl, files);
}

async function main() {
  try {
    await initHeader();
    const data = await api("/api/nav");
    $("sequence-name").textContent = data.sequence;
    const box = $("maps");
    box.replaceChildren(...data.maps.map(card));
    $("empty").hidden = data.maps.length > 0;
  } catch (err) {
    showError(err);
  }
}

main();
