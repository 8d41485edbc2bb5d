// The annotate page's list of glass instances (the sidebar): per pane its key, colour,
// glass pixels, point count, the fit's metrics (RMS, hull match, border jump), the hint
// and warnings of fit_feedback.js, and the selected pane's residual table.

import { cssColor } from "./colors.js";
import { fitFeedback, MIN_POINTS, pointClass, worstPoint } from "./fit_feedback.js";
import { flagButtons } from "./visibility.js";

const $ = (id) => document.getElementById(id);

function fmtMm(x) { return x === null || x === undefined ? "—" : `${x.toFixed(1)} mm`; }


/** The sidebar list: one entry per pane with its key, colour, glass pixels, points, fit
 * metrics, hint, warnings and (selected) residual table. ctx: {store, select(id), decorate(list)}. */
export function renderInstances(ctx) {
  const { store } = ctx;
  const list = $("instances");
  const model = store.model;
  list.replaceChildren();
  model.ids.forEach((id, pos) => {
    const li = document.createElement("li");
    const selected = id === store.selectedId;
    li.className = "instance" + (selected ? " selected" : "");
    li.dataset.maskId = String(id);
    const fit = store.fits.get(id);
    const info = (store.instances || []).find((i) => i.mask_id === id) || null;
    const n = model.count(id);

    const head = document.createElement("button");
    head.type = "button";
    head.className = "instance-head";
    head.title = `Select instance ${id}` + (pos < 9 ? ` (key ${pos + 1})` : "");
    head.setAttribute("aria-pressed", String(selected));
    head.innerHTML = `<span class="key">${pos < 9 ? pos + 1 : ""}</span>`
      + `<span class="swatch" style="background:${cssColor(id)}"></span>`
      + `<span class="name">Instance ${id}</span>`
      + `<span class="px">${info ? info.pixel_count.toLocaleString() + " px" : ""}</span>`
      + `<span class="count" data-points="${n}">${n} point${n === 1 ? "" : "s"}</span>`;
    head.addEventListener("click", () => ctx.select(id));
    if (ctx.flags) { // the eye and the lock (visibility.js)
      const row = document.createElement("div");
      row.className = "instance-row";
      row.append(head, flagButtons(ctx.flags, id));
      li.append(row);
      li.classList.toggle("hidden-instance", ctx.flags.isHidden(id));
      li.classList.toggle("locked-instance", ctx.flags.isLocked(id));
    } else {
      li.append(head);
    }

    if (n >= MIN_POINTS) { // before that there is no plane to describe: the hint says why
      const metrics = document.createElement("dl");
      metrics.className = "metrics";
      const matched = fit && fit.matched_id !== null && fit.matched_id !== undefined
        ? `${fit.hull_ratio !== null ? fit.hull_ratio.toFixed(2) : "—"} → instance ${fit.matched_id}`
        : fit ? "no match" : "—";
      const rows = [
        ["RMS", fit ? fmtMm(fit.rms_mm) : "…", "Root-mean-square distance of the points to their plane", "rms"],
        ["Hull", matched, "Share of the points' convex hull covered by the matched instance, and that instance", "hull"],
        ["Border", fit ? fmtMm(fit.border_jump_mm) : "…", "Median |plane − sensor depth| just outside the pane", "border"],
      ];
      for (const [k, v, tip, cls] of rows) {
        const dt = document.createElement("dt");
        dt.textContent = k;
        dt.title = tip;
        const dd = document.createElement("dd");
        dd.textContent = v;
        dd.className = `metric-${cls}`;
        dd.title = tip;
        metrics.append(dt, dd);
      }
      li.append(metrics);
    }
    const feedback = fitFeedback(fit, n, { keyOf: (k) => model.ids.indexOf(k) + 1 });
    if (feedback.hint) {
      const hint = document.createElement("p");
      hint.className = "fit-hint";
      hint.textContent = feedback.hint;
      li.append(hint);
    }
    if (feedback.warnings.length) {
      const ul = document.createElement("ul");
      ul.className = "warnings";
      for (const w of feedback.warnings) {
        const item = document.createElement("li");
        item.textContent = w.text;
        item.title = `${w.code}: ${w.detail}`;
        item.dataset.code = w.code;
        ul.append(item);
      }
      li.append(ul);
    } else if (feedback.ok) {
      const ok = document.createElement("p");
      ok.className = "fit-ok";
      ok.textContent = "plane fits";
      li.append(ok);
    }
    if (selected && n > 0) li.append(residualTable(ctx, id, fit));
    list.append(li);
  });
  ctx.decorate?.(list);
}

/** The residual legend's keys: [class, word, tooltip] (docs/pages.md, Residual colours). */
const LEGEND_KEYS = [
  ["good", "fine", "Fine: under half the limit (sensor noise and the 5x5 depth window)"],
  ["check", "worth a look", "Worth a look: over half the sensor's limit, under the limit"],
  ["bad", "off the plane", "Off the plane: at or over the limit, or named by the fit's verdict"],
];

function residualTable(ctx, id, fit) {
  const { store } = ctx;
  const table = document.createElement("table");
  table.className = "residuals";
  table.innerHTML = "<thead><tr><th title='Point number'>#</th><th title='Pixel (u, v)'>pixel</th>"
    + "<th title='Signed distance of the point to the fitted plane'>residual</th></tr></thead>";
  const body = document.createElement("tbody");
  const worst = worstPoint(fit);
  store.model.get(id).forEach((p, i) => {
    const tr = document.createElement("tr");
    const r = fit && fit.residuals_mm ? fit.residuals_mm[i] : undefined;
    if (i === worst) tr.className = "worst";
    if (store.selectedPoint && store.selectedPoint.id === id && store.selectedPoint.index === i) {
      tr.classList.add("selected");
    }
    const cls = pointClass(fit, i);
    tr.innerHTML = `<td>${i + 1}</td><td>${p[0]}, ${p[1]}</td>`
      + `<td class="residual${cls ? " res-" + cls : ""}">${r === undefined ? "…" : r === null ? "not used"
        : `${r > 0 ? "+" : ""}${r.toFixed(1)} mm`}${i === worst ? " (worst)" : ""}</td>`;
    tr.title = "Select this point (arrow keys nudge it)";
    tr.addEventListener("click", () => store.set({ selectedPoint: { id, index: i } }));
    body.append(tr);
  });
  table.append(body);
  const wrap = document.createElement("div");
  wrap.className = "residual-box";
  const legend = document.createElement("p");
  legend.className = "residual-legend";
  legend.title = "Residual: the point's distance to the fitted plane, against the limit the sensor's "
    + "noise explains at its depth: 3 sigma(z) + 3 mm, 7.5 mm at 1 m, 14 mm at 2 m, 25 mm at 3 m "
    + "(docs/pages.md, Residual colours)";
  // short words that wrap between keys (never inside one); the rule of each in its tooltip
  for (const [cls, word, tip] of LEGEND_KEYS) {
    const key = document.createElement("span");
    key.className = "res-key";
    key.title = tip;
    key.innerHTML = `<i class="res-${cls}"></i>${word}`;
    legend.append(key);
  }
  wrap.append(table, legend);
  return wrap;
}

