// The benchmark page: `glassrecon eval` over the dataset as a background job (one per
// prior; the progress survives a reload), the Table-I-style result, a per-sample scatter
// plot of one method against another (click a dot: that sample's compare page), and
// JSON / CSV downloads.
//
// URL: /benchmark?prior=NAME

import { ApiError, api, formatTime, initHeader, meta, pageUrl, showError, STATUS_LABELS, toast } from "./api.js";
import { AGREEMENT_NOTE, bestValues, fmt, METHOD_LABELS, methodBoxes, methodTitle } from "./compare.js";
import { DEFAULT_METHODS, MASK_NOTE, maskStatement, methodOptionParams, usesGlassMask } from "./request.js";
import { plural } from "./text.js";

const $ = (id) => document.getElementById(id);
const SVG = "http://www.w3.org/2000/svg";
const ACTIVE = ["queued", "running"];
const GROUP_LABELS = { all: "All", easy: "Easy", hard: "Hard", glass: "Glass only" };
const SPLIT_COLORS = { easy: "#4ea1ff", hard: "#ffb84d" };
const POLL_MS = 1000;
/** Workflow statuses a benchmark may evaluate; accepted (inspected GT) by default. */
export const STATUS_CHOICES = ["accepted", "labeled", "in_progress", "rejected", "unlabeled"];
const DEFAULT_STATUSES = ["accepted"];

const state = {
  prior: new URLSearchParams(location.search).get("prior") || "",
  priors: [],  // names, from GET /api/meta
  status: null,
  result: null,
  resultJobId: null,
  timer: null,
  eligible: null, // {status: samples with GT and the prior}, from GET /api/benchmark/{prior}
};

// ------------------------------------------------------------------ status and progress

function duration(s) {
  if (s == null || !Number.isFinite(s)) return "";
  if (s < 60) return `${s.toFixed(s < 10 ? 1 : 0)} s`;
  const m = Math.floor(s / 60);
  return `${m} min ${Math.round(s - 60 * m)} s`;
}

function renderProgress(st) {
  const job = st.job;
  const box = $("progress");
  const bar = $("progress-bar");
  const status = job ? job.status : "none";
  box.dataset.status = status;
  document.body.dataset.jobStatus = status;
  const pct = job ? Math.round(100 * (job.fraction || 0)) : 0;
  bar.firstElementChild.style.width = `${pct}%`;
  bar.setAttribute("aria-valuenow", String(pct));
  let text;
  const n = (k) => plural(k, "sample");
  if (!job) {
    text = "No benchmark has run for this prior yet.";
  } else if (ACTIVE.includes(status) && job.cancel_requested) {
    const flying = (job.current || []).length;
    text = `Cancelling: waiting for ${flying ? plural(flying, "sample") + " in flight" : "the samples in flight"}`
      + ` to finish (${job.done} of ${n(job.total)} done)…`;
  } else if (ACTIVE.includes(status)) {
    text = `${status === "queued" ? "Starting" : "Running"}: ${job.done} of ${n(job.total)}`
      + (job.skipped ? ` (${job.skipped} skipped)` : "")
      + (job.elapsed_s ? ` · ${duration(job.elapsed_s)} elapsed` : "")
      + (job.eta_s != null && job.done < job.total ? ` · about ${duration(job.eta_s)} left` : "")
      + (job.current?.length ? ` · now ${job.current.join(", ")}` : "")
      + ` · started by ${job.user || "?"}; you may reload or leave this page`;
  } else if (status === "done") {
    text = `Done: ${n(job.done)}` + (job.skipped ? ` (${job.skipped} skipped)` : "")
      + ` in ${duration(job.elapsed_s)} · finished ${formatTime(job.finished_at)}`
      + (job.lacking ? ` · ${n(job.lacking)} without ground truth or the prior` : "");
  } else if (status === "failed") {
    text = `Failed after ${job.done} of ${n(job.total)}: ${job.error || "unknown error"}`;
  } else if (status === "cancelled") {
    text = `Cancelled after ${job.done} of ${n(job.total)}; nothing was saved.`;
  } else {
    text = `${status[0].toUpperCase()}${status.slice(1)}: ${job.message || ""} (${job.done} of ${n(job.total)})`;
  }
  const res = st.result;
  if (res && (!job || res.job_id !== job.id)) {
    text += ` · showing the last completed result (${formatTime(res.finished_at)}, ${n(res.samples)})`;
  }
  $("progress-text").textContent = text;
  const active = ACTIVE.includes(status);
  $("run").disabled = active;
  $("run").textContent = active ? (job.cancel_requested ? "Cancelling…" : "Running…") : "Run benchmark";
  $("cancel").hidden = !active || !!job.cancel_requested;
  if (st.eligible) { state.eligible = st.eligible; renderStatusBoxes(); }
  for (const id of ["download-json", "download-csv"]) {
    const a = $(id);
    a.setAttribute("aria-disabled", res ? "false" : "true");
    if (res) a.href = id === "download-json" ? `${res.urls.json}?download=1` : res.urls.csv;
    else a.removeAttribute("href");
  }
}

async function refresh() {
  const st = await api(`/api/benchmark/${encodeURIComponent(state.prior)}`);
  state.status = st;
  renderProgress(st);
  const active = st.job && ACTIVE.includes(st.job.status);
  if (st.result && st.result.job_id !== state.resultJobId) {
    state.result = await api(st.result.urls.json);
    state.resultJobId = st.result.job_id;
    renderResult(state.result);
  } else if (!st.result && state.resultJobId) {
    state.result = null;
    state.resultJobId = null;
    renderResult(null);
  }
  clearTimeout(state.timer);
  if (active) state.timer = setTimeout(() => refresh().catch(showError), POLL_MS);
  return st;
}

// ------------------------------------------------------------------ Table I

function renderResult(res) {
  const head = $("table-head");
  const body = $("table-rows");
  head.replaceChildren();
  body.replaceChildren();
  if (!res) {
    body.innerHTML = '<tr><td class="muted">no result yet: run the benchmark</td></tr>';
    $("table-filter").textContent = "";
    renderPlot();
    return;
  }
  const groups = res.groups || ["all", "easy", "hard", "glass"];
  const methods = res.job.methods;
  const g1 = document.createElement("tr");
  g1.className = "group";
  g1.innerHTML = "<th></th>";
  const g2 = document.createElement("tr");
  g2.innerHTML = '<th scope="col">Method</th>';
  for (const g of groups) {
    const th = document.createElement("th");
    th.colSpan = 2;
    th.className = "sep";
    th.scope = "colgroup";
    th.textContent = `${GROUP_LABELS[g] || g} (n=${res.counts[g] ?? 0})`;
    th.title = g === "glass" ? "images with glass ground truth, metrics over glass pixels only"
      : g === "all" ? "every evaluated image" : `images whose sensor AbsRel is ${g === "easy" ? "≤" : ">"} 0.03`;
    g1.append(th);
    for (const [k, label] of [["absrel", "AbsRel ↓"], ["delta1", "δ1 ↑"]]) {
      const t = document.createElement("th");
      t.scope = "col";
      t.textContent = label;
      if (k === "absrel") t.className = "sep";
      g2.append(t);
    }
  }
  head.append(g1, g2);
  const rows = methods.map((m) => ({ method: m, ...res.methods[m] }));
  const columns = [];
  for (const g of groups) {
    columns.push({ key: `${g}.absrel`, get: (r) => r[g]?.absrel, lower: true });
    columns.push({ key: `${g}.delta1`, get: (r) => r[g]?.delta1, lower: false });
  }
  // a method scored against GT from its own sensor planes (planes vs clicked GT) only agrees
  // with the annotators: marked ‡ and kept out of the stars
  const agreement = new Set(res.agreement || []);
  const best = bestValues(rows.filter((r) => !agreement.has(r.method)), columns);
  for (const r of rows) {
    const tr = document.createElement("tr");
    tr.dataset.method = r.method;
    const name = document.createElement("td");
    name.textContent = (METHOD_LABELS[r.method] || r.method) + (agreement.has(r.method) ? " ‡" : "");
    name.title = methodTitle(r.method) + (agreement.has(r.method) ? `. ${res.agreement_note || AGREEMENT_NOTE}` : "");
    if (agreement.has(r.method)) tr.classList.add("agreement");
    tr.append(name);
    for (const col of columns) {
      const td = document.createElement("td");
      const v = col.get(r);
      td.textContent = fmt.rel(v);
      if (col.key.endsWith("absrel")) td.classList.add("sep");
      if (v != null && !agreement.has(r.method) && best.get(col.key) === v.toFixed(3)) td.classList.add("best");
      const g = col.key.split(".")[0];
      td.title = v == null ? "no image in this group" : `${v} (mean over ${r[g]?.n == null ? "? images" : plural(r[g].n, "image")})`;
      tr.append(td);
    }
    body.append(tr);
  }
  $("table-filter").textContent = filterText(res.job, res.counts.all) + ".";
  $("table-caption").textContent = `${res.title}. `
    + "Per-image AbsRel (mean |pred − GT| / GT, lower is better ↓) and δ1 (share of pixels within a factor "
    + "1.25 of GT, higher is better ↑), averaged over images. Easy: the sensor's own AbsRel ≤ 0.03; hard: "
    + `above. Glass only: over glass pixels. ★ best per column. Seed ${res.job.seed}, `
    + `${maskStatement(res.job.use_mask)}.`
    + (methods.some(usesGlassMask) ? ` ${MASK_NOTE}.` : "")
    + (agreement.size ? ` ${res.agreement_note || AGREEMENT_NOTE}.` : "")
    + (res.split_pixels ? ` Easy / hard decided on the pixels with both a sensor reading and GT: `
      + `median ${res.split_pixels.median} px per sample (min ${res.split_pixels.min})`
      + (res.sensor_glass_coverage == null ? "" : `; the sensor reads ${Math.round(100 * res.sensor_glass_coverage)} % of the glass`)
      + "." : "");
  const skipped = res.skipped || [];
  $("skipped-box").hidden = !skipped.length;
  $("skipped").replaceChildren(...skipped.map((s) => {
    const li = document.createElement("li");
    li.textContent = `${s.stem}: ${s.reason}`;
    return li;
  }));
  fillPlotSelects(methods);
  renderPlot();
}

// ------------------------------------------------------------------ scatter plot

function fillPlotSelects(methods) {
  const pick = (id, preferred) => {
    const sel = $(id);
    const old = sel.value;
    sel.replaceChildren(...methods.map((m) => {
      const o = document.createElement("option");
      o.value = m;
      o.textContent = METHOD_LABELS[m] || m;
      return o;
    }));
    sel.value = methods.includes(old) ? old : preferred;
  };
  const x = methods.includes("local") ? "local" : methods[0];
  const y = methods.includes("robust") && x !== "robust" ? "robust" : methods[Math.min(1, methods.length - 1)];
  pick("plot-x", x);
  pick("plot-y", y);
}

function niceStep(span, n) {
  const raw = span / Math.max(1, n);
  const mag = 10 ** Math.floor(Math.log10(raw));
  for (const m of [1, 2, 5, 10]) if (m * mag >= raw) return m * mag;
  return 10 * mag;
}

function decimals(step) {
  return Math.max(0, Math.min(6, -Math.floor(Math.log10(step) + 1e-9)));
}

/** Axis domain and ticks: linear (1-2-5 steps, from 0 for AbsRel) or log (decades). */
export function axis(values, { log, isDelta }) {
  const v = values.filter((x) => Number.isFinite(x) && (!log || x > 0));
  let lo = Math.min(...v), hi = Math.max(...v);
  if (!v.length) { lo = 0; hi = 1; }
  if (log) {
    let a = Math.floor(Math.log10(lo)), b = Math.ceil(Math.log10(hi));
    if (b <= a) b = a + 1;
    const ticks = [];
    for (let e = a; e <= b; e++) for (const m of [1, 2, 5]) {
      const t = m * 10 ** e;
      if (t >= 10 ** a && t <= 10 ** b) ticks.push(t);
    }
    return { lo: 10 ** a, hi: 10 ** b, ticks, log: true, fmt: (t) => (t >= 1 ? t.toFixed(0) : t.toPrecision(1)) };
  }
  if (isDelta) { hi = Math.min(1, hi + 0.02 * (hi - lo || 1)); lo = Math.max(0, lo - 0.05 * (hi - lo || 1)); }
  else { lo = 0; hi = hi > 0 ? hi * 1.08 : 1; }
  const step = niceStep(hi - lo, 6);
  lo = Math.floor(lo / step + 1e-9) * step;
  hi = Math.ceil(hi / step - 1e-9) * step;
  if (hi <= lo) hi = lo + step;
  const ticks = [];
  for (let t = lo; t <= hi + step * 1e-6; t += step) ticks.push(+t.toFixed(10));
  const d = decimals(step);
  return { lo, hi, ticks, log: false, fmt: (t) => t.toFixed(d) };
}

function el(name, attrs = {}, text = "") {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  if (text) e.textContent = text;
  return e;
}

/** Per-sample points {stem, split, x, y} of `metric` for methods mx, my (from the CSV rows). */
export function pointsOf(res, mx, my, metric) {
  const by = new Map();
  for (const r of res.rows || []) {
    if (r.method !== mx && r.method !== my) continue;
    const p = by.get(r.stem) || { stem: r.stem, split: r.split };
    if (r.method === mx) p.x = r[metric];
    if (r.method === my) p.y = r[metric];
    by.set(r.stem, p);
  }
  return [...by.values()].filter((p) => p.x != null && p.y != null);
}

function renderPlot() {
  const svg = $("scatter");
  svg.replaceChildren();
  const res = state.result;
  const W = +svg.getAttribute("width"), H = +svg.getAttribute("height");
  const m = { l: 78, r: 18, t: 18, b: 64 };
  const size = Math.min(W - m.l - m.r, H - m.t - m.b);
  $("plot-box").hidden = !res;
  $("plot-empty").hidden = !!res;
  if (!res) {
    $("plot-summary").textContent = "";
    $("plot-legend").replaceChildren();
    return;
  }
  const mx = $("plot-x").value, my = $("plot-y").value, metric = $("plot-metric").value;
  const log = $("plot-log").checked;
  const isDelta = metric.endsWith("delta1");
  const pts = pointsOf(res, mx, my, metric).filter((p) => !log || (p.x > 0 && p.y > 0));
  const ax = axis(pts.flatMap((p) => [p.x, p.y]), { log, isDelta });
  const t = (v) => (ax.log ? (Math.log10(v) - Math.log10(ax.lo)) / (Math.log10(ax.hi) - Math.log10(ax.lo))
    : (v - ax.lo) / (ax.hi - ax.lo));
  const X = (v) => m.l + t(v) * size;
  const Y = (v) => m.t + size - t(v) * size;

  const grid = el("g", { class: "grid" });
  const ticks = el("g", { class: "tick" });
  for (const tv of ax.ticks) {
    grid.append(el("line", { x1: X(tv), x2: X(tv), y1: m.t, y2: m.t + size }));
    grid.append(el("line", { x1: m.l, x2: m.l + size, y1: Y(tv), y2: Y(tv) }));
    ticks.append(el("text", { x: X(tv), y: m.t + size + 18, "text-anchor": "middle" }, ax.fmt(tv)));
    ticks.append(el("text", { x: m.l - 8, y: Y(tv) + 4, "text-anchor": "end" }, ax.fmt(tv)));
  }
  svg.append(grid);
  svg.append(el("rect", { x: m.l, y: m.t, width: size, height: size, fill: "none", stroke: "#5a6472" }));
  svg.append(ticks);
  svg.append(el("line", { x1: X(ax.lo), y1: Y(ax.lo), x2: X(ax.hi), y2: Y(ax.hi), stroke: "#a9b1bd",
    "stroke-dasharray": "6 5", "stroke-width": 1.5, class: "diagonal" }));

  const metricText = {
    absrel: "AbsRel, whole image (|pred − GT| / GT, unitless)",
    glass_absrel: "AbsRel, glass only (|pred − GT| / GT, unitless)",
    delta1: "δ1, whole image (fraction of pixels)",
    glass_delta1: "δ1, glass only (fraction of pixels)",
  }[metric];
  const name = (k) => METHOD_LABELS[k] || k;
  svg.append(el("text", { x: m.l + size / 2, y: m.t + size + 44, "text-anchor": "middle", class: "axis-label" },
    `${name(mx)}: ${metricText}`));
  const yl = el("text", { x: 0, y: 0, "text-anchor": "middle", class: "axis-label",
    transform: `translate(${m.l - 58}, ${m.t + size / 2}) rotate(-90)` }, `${name(my)}: ${metricText}`);
  svg.append(yl);
  // which side of the diagonal is better for y
  const yBetterBelow = !isDelta;
  svg.append(el("text", { x: m.l + size - 8, y: m.t + size - 10, "text-anchor": "end", fill: "#a9b1bd" },
    `${yBetterBelow ? name(my) : name(mx)} better ↘`));
  svg.append(el("text", { x: m.l + 8, y: m.t + 18, "text-anchor": "start", fill: "#a9b1bd" },
    `↖ ${yBetterBelow ? name(mx) : name(my)} better`));

  const dots = el("g", { class: "dots" });
  for (const p of pts) {
    const a = el("a", { href: compareUrl(res, p.stem),
      class: "dot", "data-stem": p.stem, "aria-label": `${p.stem}: open on the compare page` });
    a.append(el("circle", { cx: X(Math.min(Math.max(p.x, ax.lo), ax.hi)), cy: Y(Math.min(Math.max(p.y, ax.lo), ax.hi)),
      r: 5.5, fill: SPLIT_COLORS[p.split] || "#ccc", "fill-opacity": 0.85, stroke: "#0b0d10", "stroke-width": 1 }));
    a.append(el("title", {}, `${p.stem} (${p.split})\n${name(mx)}: ${p.x.toFixed(4)}\n${name(my)}: ${p.y.toFixed(4)}\nclick: compare page`));
    dots.append(a);
  }
  svg.append(dots);

  const legend = $("plot-legend");
  legend.replaceChildren(...Object.entries(SPLIT_COLORS).map(([k, c]) => {
    const s = document.createElement("span");
    s.innerHTML = `<i style="background:${c};border-radius:50%"></i>${k} (${pts.filter((p) => p.split === k).length})`;
    return s;
  }));
  const yBetter = pts.filter((p) => (isDelta ? p.y > p.x : p.y < p.x)).length;
  const same = pts.filter((p) => p.y === p.x).length;
  $("plot-summary").textContent = mx === my ? "Choose two different methods."
    : `${name(my)} is better than ${name(mx)} on ${yBetter} of ${plural(pts.length, "sample")}`
      + (same ? ` (equal on ${same})` : "") + ".";
}

/** The compare page of `stem` with the job's requests (seed, glass mask, options), so it
 * shows the numbers of this table. */
export function compareUrl(res, stem) {
  const reqs = Object.values(res.requests || {});
  const options = Object.fromEntries(reqs.filter((r) => Object.keys(r.options || {}).length)
    .map((r) => [r.method, r.options]));
  return pageUrl("compare", stem, {
    prior: res.job.prior, methods: res.job.methods.join(","), seed: String(res.job.seed ?? 0),
    use_mask: res.job.use_mask ? "true" : "false", ...methodOptionParams(options), from: "benchmark",
  });
}

// ------------------------------------------------------------------ controls

async function start() {
  const methods = [...$("methods").querySelectorAll("input:checked")].map((i) => i.value);
  if (!methods.length) { toast("Choose at least one method.", "info"); return; }
  const statuses = chosenStatuses();
  if (!statuses.length) { toast("Choose at least one status of samples to evaluate.", "info"); return; }
  $("run").disabled = true;
  let refused = null;
  try {
    await api(`/api/benchmark/${encodeURIComponent(state.prior)}`, { method: "POST", body: { methods, statuses } });
  } catch (err) {
    if (err instanceof ApiError && err.status === 409) toast(err.message, "info");
    else if (err instanceof ApiError && err.status === 422) refused = err.message;
    else showError(err);
  }
  await refresh();
  if (refused) showFilterNote(refused);
}

async function cancel() {
  $("cancel").hidden = true; // at once: the samples in flight finish first
  $("progress-text").textContent = "Cancelling: waiting for the samples in flight to finish…";
  try {
    await api(`/api/benchmark/${encodeURIComponent(state.prior)}/cancel`, { method: "POST" });
  } catch (err) { showError(err); }
  await refresh();
}

// ------------------------------------------------------------------ status filter

/** "accepted: 8 samples" (the statuses a job evaluated), with what it left out. */
export function filterText(job, count) {
  const which = (job.statuses && job.statuses.length ? job.statuses : null);
  const head = which ? `${which.map((k) => (STATUS_LABELS[k] || k).toLowerCase()).join(", ")}: ` : "all statuses: ";
  const left = Object.entries(job.left_out || {}).filter(([, k]) => k > 0)
    .map(([k, c]) => `${c} ${(STATUS_LABELS[k] || k).toLowerCase()}`);
  return head + plural(count, "sample") + (left.length ? ` (left out: ${left.join(", ")})` : "");
}

function chosenStatuses() {
  return [...$("statuses").querySelectorAll("input:checked")].map((i) => i.value);
}

function renderStatusBoxes() {
  const box = $("statuses");
  const chosen = box.querySelector("input") ? chosenStatuses() : DEFAULT_STATUSES;
  for (const el of [...box.querySelectorAll("label")]) el.remove();
  for (const k of STATUS_CHOICES) {
    const label = document.createElement("label");
    const input = document.createElement("input");
    input.type = "checkbox";
    input.value = k;
    input.checked = chosen.includes(k);
    input.addEventListener("change", () => showFilterNote());
    const count = state.eligible ? state.eligible[k] ?? 0 : null;
    label.title = count === null ? STATUS_LABELS[k]
      : `${plural(count, "sample")} with ground truth and this prior are ${(STATUS_LABELS[k] || k).toLowerCase()}`;
    label.append(input, ` ${(STATUS_LABELS[k] || k).toLowerCase()}${count === null ? "" : ` (${count})`}`);
    box.append(label);
  }
  showFilterNote();
}

/** Fewer samples than this under the chosen statuses: the note offers the other statuses. */
export const FEW_SAMPLES = 5;

const statusWord = (k) => (STATUS_LABELS[k] || k).toLowerCase();

/** "accepted (1) · labeled (9) · all (12)": how many samples each choice would take
 * (statuses with samples, and the chosen ones), from `eligible` ({status: count}). */
export function filterCounts(eligible, chosen = []) {
  const all = STATUS_CHOICES.reduce((a, k) => a + (eligible[k] || 0), 0);
  const parts = STATUS_CHOICES.filter((k) => eligible[k] || chosen.includes(k))
    .map((k) => `${statusWord(k)} (${eligible[k] || 0})`);
  return [...parts, `all (${all})`].join(" · ");
}

function tick(statuses) {
  for (const input of $("statuses").querySelectorAll("input")) {
    if (statuses.includes(input.value)) input.checked = true;
  }
  showFilterNote();
}

/** Say, before a run, when the chosen statuses have no sample to evaluate (the warning
 * note, or `text`), and under the boxes how many each status would take; when the chosen
 * ones take few (< FEW_SAMPLES), offer the others there (one click ticks them). */
function showFilterNote(text = null) {
  const note = $("filter-note");
  if (!text && state.eligible) {
    const chosen = chosenStatuses();
    renderFilterCounts(chosen);
    const have = chosen.reduce((a, k) => a + (state.eligible[k] || 0), 0);
    if (chosen.length && !have) {
      const other = STATUS_CHOICES.filter((k) => !chosen.includes(k) && state.eligible[k]);
      text = `No ${chosen.map(statusWord).join(" or ")} sample has ground truth and this prior yet`
        + (other.length ? ` (there are ${other.map((k) => `${state.eligible[k]} ${statusWord(k)}`).join(", ")})` : "")
        + ": accept samples on the review page, or tick other statuses.";
    }
  }
  note.hidden = !text;
  note.textContent = text || "";
}

function renderFilterCounts(chosen) {
  const box = $("filter-counts");
  box.replaceChildren(`Samples with ground truth and this prior: ${filterCounts(state.eligible, chosen)}.`);
  const have = chosen.reduce((a, k) => a + (state.eligible[k] || 0), 0);
  const other = STATUS_CHOICES.filter((k) => !chosen.includes(k) && state.eligible[k]);
  if (!chosen.length || have >= FEW_SAMPLES || !other.length) return;
  const offers = other.map((k) => [`+ ${statusWord(k)} (${state.eligible[k]})`, [k]]);
  if (other.length > 1) {
    const total = STATUS_CHOICES.reduce((a, k) => a + (state.eligible[k] || 0), 0);
    offers.push([`all (${total})`, other]);
  }
  box.append(` Only ${plural(have, "sample")} chosen; also evaluate: `);
  for (const [label, statuses] of offers) {
    const b = document.createElement("button");
    b.type = "button";
    b.className = "filter-offer";
    b.textContent = label;
    b.title = `Tick ${statuses.map(statusWord).join(", ")} too (their ground truth was not accepted by a reviewer)`;
    b.addEventListener("click", () => tick(statuses));
    box.append(b, " ");
  }
}

async function selectPrior(name) {
  state.prior = name;
  state.result = null;
  state.resultJobId = null;
  history.replaceState(null, "", `/benchmark?prior=${encodeURIComponent(name)}`);
  renderResult(null);
  const st = await refresh();
  const last = st.job?.methods || st.result?.methods;
  methodBoxes($("methods"), last?.length ? last : DEFAULT_METHODS, !!st.metric);
  renderStatusBoxes();
}

async function main() {
  const [, info] = await Promise.all([initHeader(), meta()]);
  $("dataset-name").textContent = info.dataset ? `· ${info.dataset}` : "";
  state.priors = info.priors || [];
  const select = $("prior");
  for (const p of state.priors) {
    const o = document.createElement("option");
    o.value = p;
    o.textContent = p;
    select.append(o);
  }
  if (!state.priors.length) {
    $("run").disabled = true;
    $("progress-text").textContent = "This dataset has no priors (priors/NAME/prior.json): run `glassrecon prior` first.";
    document.body.dataset.ready = "true";
    return;
  }
  if (!state.priors.includes(state.prior)) state.prior = state.priors[0];
  select.value = state.prior;
  select.addEventListener("change", () => selectPrior(select.value).catch(showError));
  $("controls").addEventListener("submit", (e) => { e.preventDefault(); start().catch(showError); });
  $("cancel").addEventListener("click", () => cancel().catch(showError));
  for (const id of ["plot-x", "plot-y", "plot-metric", "plot-log"]) $(id).addEventListener("change", renderPlot);
  await selectPrior(state.prior);
  document.body.dataset.ready = "true";
}

if (document.body.classList.contains("page-benchmark")) {  // tests import the helpers
  window.glassrecon = { state, refresh };
  main().catch((err) => { showError(err); document.body.dataset.ready = "error"; });
}
