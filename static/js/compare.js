// The compare page: one sample and one prior, aligned by several methods side by side.
// RGB, sensor depth, ground truth and the prior; each method's aligned depth and its
// relative error map (one colour scale for all, glass outlined); a metrics table with the
// best value of each column marked; a link per method to the 3D view that carries the
// method's whole alignment request (seed, glass mask, options), and a line stating
// whether the glass mask was used.
//
// URL: /compare?stem=STEM&prior=NAME&methods=global,local,robust&seed=0&use_mask=false
//      [&opt.METHOD.NAME=VALUE ...]

import {
  api, initHeader, neighbour, pageUrl, sampleUrl, showError, stemFromLocation, toast,
} from "./api.js";
import { drawColorbar, rangeFromHeaders } from "./colorbar.js";
import { attachProbe } from "./compare_probe.js";
import {
  DEFAULT_METHODS, MASK_METHODS, MASK_NOTE, maskStatement, METHOD_LABELS, METHOD_NAMES, methodInfo,
  methodOptionParams, methodOptions, usesGlassMask,
} from "./request.js";

// The methods, their labels and the default set are the server's registry (GET /api/meta,
// read by request.js): a method registered on the server shows up here.
export { MASK_METHODS, MASK_NOTE, METHOD_LABELS };
const $ = (id) => document.getElementById(id);
export const METHODS = METHOD_NAMES;
/** Tooltip of a method's name in a table. */
export function methodTitle(m) {
  return MASK_METHODS.includes(m) ? `${m}: ${MASK_NOTE.slice(2)}` : m;
}
/** The one definition of the sensor's AbsRel (the badge, the raw row, the easy / hard
 * split; the server sends it as sensor.definition). */
export const SENSOR_ABSREL = "Sensor AbsRel: mean |raw − GT| / GT over the pixels where both the "
  + "sensor and the ground truth have a value (missing readings are left out); the published "
  + "easy / hard criterion: easy ≤ 0.03.";

const params = new URLSearchParams(location.search);
const state = {
  stem: null,
  prior: params.get("prior") || "",
  methods: (params.get("methods") || "").split(",").filter((m) => METHODS.includes(m)),
  seed: Math.max(0, Number.parseInt(params.get("seed") || "0", 10) || 0),
  useMask: ["true", "1", "yes", "on"].includes((params.get("use_mask") || "").toLowerCase()),
  options: methodOptions(params),
  detail: null,
  result: null,
  metric: null,
  objectUrls: [],
  runId: 0,
};
if (!state.methods.length) state.methods = [...DEFAULT_METHODS];

// ------------------------------------------------------------------ formatting

export const fmt = {
  rel: (v) => (v == null ? "—" : v.toFixed(3)),
  num: (v) => (v == null ? "—" : Math.abs(v) >= 1e4 || (Math.abs(v) < 1e-3 && v !== 0)
    ? v.toExponential(3) : v.toPrecision(4)),
  pct: (v) => (v == null ? "—" : `${(100 * v).toFixed(1)} %`),
  ms: (s) => (s == null ? "—" : s < 1 ? `${(1000 * s).toFixed(1)} ms` : `${s.toFixed(2)} s`),
};

/**
 * Best value per column among `rows`: columns are {key, get(row) -> number, lower} (lower
 * is better for AbsRel, higher for delta1), compared as printed (3 decimals), like the
 * CLI's table; only when at least two rows have a value. Returns Map(key -> printed best).
 */
export function bestValues(rows, columns) {
  const best = new Map();
  for (const { key, get, lower } of columns) {
    const vals = rows.map(get).filter((v) => v != null && Number.isFinite(v)).map((v) => v.toFixed(3));
    if (vals.length < 2) continue;
    const nums = vals.map(Number);
    best.set(key, (lower ? Math.min(...nums) : Math.max(...nums)).toFixed(3));
  }
  return best;
}

const COLUMNS = [
  { key: "image.absrel", get: (m) => m.image?.absrel, lower: true },
  { key: "image.delta1", get: (m) => m.image?.delta1, lower: false },
  { key: "glass.absrel", get: (m) => m.glass?.absrel, lower: true },
  { key: "glass.delta1", get: (m) => m.glass?.delta1, lower: false },
];

// ------------------------------------------------------------------ images

function forgetImages() {
  for (const u of state.objectUrls) URL.revokeObjectURL(u);
  state.objectUrls = [];
}

/** Fetch a PNG into a new <img> inside `wrap`; resolves to its value range (headers). */
async function loadImage(wrap, url, alt) {
  wrap.replaceChildren();
  const note = document.createElement("div");
  note.className = "loading";
  note.textContent = "loading…";
  wrap.append(note);
  try {
    const resp = await api(url, { raw: true });
    const objectUrl = URL.createObjectURL(await resp.blob());
    state.objectUrls.push(objectUrl);
    const img = new Image();
    img.alt = alt;
    img.src = objectUrl;
    await img.decode();
    img.dataset.loaded = "true";
    const link = document.createElement("a");
    link.href = url;
    link.target = "_blank";
    link.rel = "noopener";
    link.title = `${alt} (full size, new tab)`;
    link.append(img);
    wrap.replaceChildren(link);
    return rangeFromHeaders(resp);
  } catch (err) {
    note.textContent = err.message || String(err);
    note.classList.add("error");
    return null;
  }
}

function tile(container, { title, note = "", kind, method = "", best = false }) {
  const fig = document.createElement("figure");
  fig.className = "tile" + (best ? " best" : "");
  if (best) fig.title = "best AbsRel over the image";
  fig.dataset.kind = kind;
  if (method) fig.dataset.method = method;
  const cap = document.createElement("figcaption");
  const b = document.createElement("b");
  b.textContent = title;
  cap.append(b);
  if (note) {
    const n = document.createElement("span");
    n.className = "num";
    n.innerHTML = note;
    cap.append(n);
  }
  const wrap = document.createElement("div");
  wrap.className = "img-wrap";
  fig.append(cap, wrap);
  container.append(fig);
  return { fig, wrap };
}

function message(container, text) {
  const p = document.createElement("p");
  p.className = "muted";
  p.textContent = text;
  container.replaceChildren(p);
}

// ------------------------------------------------------------------ rendering

/** "on 12 % of the glass": the share of the GT pixels where the sensor has a reading (the
 * sensor's numbers are over that share only); "" when unknown. */
export function coverageText(share, where) {
  return share == null ? "" : `on ${Math.round(100 * share)} % of the ${where}`;
}

/** The ‡ note of methods whose glass depth and the GT are the same sensor planes. */
export const AGREEMENT_NOTE = "‡ agrees with the annotators' planes; not an independent accuracy";

function renderMetrics(res) {
  const body = $("metrics-rows");
  body.replaceChildren();
  // a method scored against GT from its own sensor planes is agreement: never the best
  const ok = res.methods.filter((m) => !m.error && m.independent !== false);
  const best = bestValues(ok, COLUMNS);
  const isBest = (key, v) => v != null && best.get(key) === v.toFixed(3);
  const cell = (tr, text, cls = "", title = "") => {
    const td = document.createElement("td");
    td.textContent = text;
    if (cls) td.className = cls;
    if (title) td.title = title;
    tr.append(td);
    return td;
  };
  for (const m of res.methods) {
    const tr = document.createElement("tr");
    tr.dataset.method = m.method;
    const name = cell(tr, METHOD_LABELS[m.method] || m.method);
    name.title = `${m.method}: ${m.mask_statement || maskStatement(m.use_mask, m.mask_used, m.method)}`;
    if (m.independent === false) {
      tr.classList.add("agreement");
      const mark = document.createElement("span");
      mark.className = "agreement-mark";
      mark.textContent = " ‡";
      mark.title = res.agreement_note || AGREEMENT_NOTE;
      name.append(mark);
    }
    if (m.use_mask && m.mask_used === false) {
      const mark = document.createElement("span");
      mark.className = "mask-ignored";
      mark.textContent = usesGlassMask(m.method) ? " (robust fit: mask ignored)" : " (mask ignored)";
      name.append(mark);
    }
    if (m.error) {
      const td = cell(tr, m.error, "err");
      td.colSpan = 9;
      body.append(tr);
      continue;
    }
    cell(tr, fmt.num(m.scale), "", String(m.scale));
    cell(tr, fmt.num(m.shift), "", String(m.shift));
    for (const col of COLUMNS) {
      const v = col.get(m);
      cell(tr, fmt.rel(v), m.independent !== false && isBest(col.key, v) ? "best" : "",
        v == null ? "no ground truth" : `${v} over ${col.key.startsWith("glass") ? m.glass.n : m.image.n} pixels`
        + (m.independent === false ? `. ${res.agreement_note || AGREEMENT_NOTE}` : ""));
    }
    const d = m.diagnostics || {};
    cell(tr, d.inlier_fraction == null ? "—" : fmt.pct(d.inlier_fraction), "",
      d.fallback ? `fallback: ${d.fallback}` : `${d.n_valid ?? "?"} valid pixels, ${d.n_candidates ?? 0} candidates`);
    cell(tr, fmt.ms(m.seconds), "", m.cached ? "from the cache (time of the original computation)" : "computed now");
    const td = document.createElement("td");
    const a = document.createElement("a");
    a.className = "button-link viewer-link";
    a.href = m.urls.viewer;
    a.target = "_blank";
    a.rel = "noopener";
    a.textContent = "Show in 3D ↗";
    a.title = `Open the 3D view of ${state.stem} with the same ${m.method} alignment: seed `
      + `${m.request ? m.request.seed : state.seed}, ${maskStatement(m.use_mask, m.mask_used, m.method)} (new tab)`;
    td.append(a);
    tr.append(td);
    body.append(tr);
  }
  if (res.has_gt) {
    const tr = document.createElement("tr");
    tr.className = "sensor";
    const defn = res.sensor.definition || SENSOR_ABSREL;
    cell(tr, "Raw sensor", "", `the sensor depth itself, no prior. ${defn}`);
    cell(tr, "—");
    cell(tr, "—");
    for (const col of COLUMNS) {
      const v = col.get(res.sensor);
      const glassCol = col.key.startsWith("glass");
      const cov = coverageText(glassCol ? res.sensor.glass_coverage : res.sensor.coverage,
        glassCol ? "glass" : "image");
      const td = cell(tr, fmt.rel(v), "", (v == null ? "no pixel with both a reading and GT" : defn)
        + (cov ? `; the sensor has a reading ${cov}` : ""));
      td.dataset.key = col.key;
      if (cov && col.key.endsWith("absrel")) {
        const small = document.createElement("span");
        small.className = "coverage";
        small.textContent = ` ${cov}`;
        td.append(small);
      }
    }
    cell(tr, "—");
    cell(tr, "—");
    cell(tr, "");
    body.append(tr);
  }
  let note = document.getElementById("agreement-note");
  if (!note) {
    note = document.createElement("p");
    note.id = "agreement-note";
    note.className = "muted table-note";
    $("metrics").after(note);
  }
  note.hidden = !res.agreement_note;
  note.textContent = res.agreement_note || "";
}

function bestMethod(res) {
  const ok = res.methods.filter((m) => !m.error && m.independent !== false && m.image?.absrel != null);
  if (ok.length < 2) return null;
  return ok.reduce((a, b) => (b.image.absrel < a.image.absrel ? b : a)).method;
}

async function renderImages(res) {
  forgetImages();
  // each row as many columns as it has maps: no empty fourth column under three methods
  const cols = { "input-tiles": 4, "aligned-tiles": res.methods.length, "error-tiles": res.methods.length };
  for (const [id, n] of Object.entries(cols)) {
    $(id).style.setProperty("--cols", String(Math.max(1, n)));
    $(id).style.setProperty("--aspect", `${res.width} / ${res.height}`);
    $(id).replaceChildren();
  }
  const best = bestMethod(res);
  const jobs = [];
  const inputs = $("input-tiles");
  const rgb = tile(inputs, { title: "RGB", kind: "rgb" });
  jobs.push(loadImage(rgb.wrap, res.urls.rgb, `RGB image of ${res.stem}`));
  const raw = tile(inputs, {
    title: "Sensor depth", kind: "raw",
    note: res.sensor_absrel == null ? "" : `sensor AbsRel <strong>${fmt.rel(res.sensor_absrel)}</strong> `
      + coverageText(res.sensor.coverage, "image"),
  });
  raw.fig.querySelector("figcaption .num")?.setAttribute("title", `${res.sensor.definition || SENSOR_ABSREL}; `
    + `the sensor reads ${Math.round(100 * (res.sensor.glass_coverage ?? 0))} % of the glass`);
  jobs.push(loadImage(raw.wrap, res.urls.raw, "sensor depth, colour-mapped"));
  const gt = tile(inputs, { title: "Ground truth", kind: "gt" });
  if (res.urls.gt) jobs.push(loadImage(gt.wrap, res.urls.gt, "ground-truth depth, colour-mapped"));
  else message(gt.wrap, "no ground truth yet: annotate the glass first");
  const pr = tile(inputs, { title: "Prior", kind: "prior", note: `${res.space} · ${res.metric ? "metric" : "relative"}` });
  pr.fig.title = `prior ${res.prior} (priors/${res.prior}), ${res.space} space`;
  jobs.push(loadImage(pr.wrap, res.urls.prior, `prior ${res.prior}, colour-mapped`).then(async (range) => {
    if (!range) return;
    const bar = document.createElement("div");
    bar.className = "prior-bar";
    const c = document.createElement("canvas");
    const unit = document.createElement("span");
    unit.textContent = range.unit === "m" ? "m" : `${range.unit} (prior units)`;
    bar.append(c, unit);
    pr.fig.append(bar);
    await drawColorbar(c, range, { invert: res.space === "disparity" });
  }));

  const aligned = $("aligned-tiles");
  const errors = $("error-tiles");
  for (const m of res.methods) {
    const label = METHOD_LABELS[m.method] || m.method;
    if (m.error) {
      message(tile(aligned, { title: label, kind: "aligned", method: m.method }).wrap, m.error);
      message(tile(errors, { title: label, kind: "error", method: m.method }).wrap, m.error);
      continue;
    }
    const a = tile(aligned, {
      title: label, kind: "aligned", method: m.method, best: m.method === best,
      note: `s ${fmt.num(m.scale)} · t ${fmt.num(m.shift)}`,
    });
    jobs.push(loadImage(a.wrap, m.urls.depth, `${m.method}: aligned depth`));
    const e = tile(errors, {
      title: label, kind: "error", method: m.method, best: m.method === best,
      note: m.image.absrel == null ? "" : `AbsRel <strong>${fmt.rel(m.image.absrel)}</strong> · on glass <strong>${fmt.rel(m.glass.absrel)}</strong>`,
    });
    if (m.urls.error) jobs.push(loadImage(e.wrap, m.urls.error, `${m.method}: relative error map`));
    else message(e.wrap, "no ground truth: no error map");
  }
  const dr = res.depth_range;
  jobs.push(drawColorbar($("depth-bar"), { lo: dr.min, hi: dr.max, unit: "m" }));
  const er = res.error_range;
  jobs.push(drawColorbar($("error-bar"), { lo: 0, hi: 100 * er.max, unit: "%" }).then(() => {
    const c = $("error-bar");
    c.title = `relative error 0 – ${(100 * er.max).toFixed(0)} % of the ground-truth depth; larger errors are clipped to dark red`;
    c.setAttribute("aria-label", c.title);
  }));
  $("error-bar-label").textContent = `% of the GT depth (0 – ${(100 * er.max).toFixed(0)} %, one scale for all methods)`;
  await Promise.all(jobs);
  // the value under the cursor on every map, the same pixel on all of them
  attachProbe(document.querySelector("main"), {
    width: res.width, height: res.height, methods: res.methods.filter((m) => !m.error).map((m) => m.method),
    request: () => ({ prior: state.prior, methods: state.methods, seed: state.seed,
                      use_mask: state.useMask, options: chosenOptions() }),
    url: sampleUrl(state.stem, "/values"),
  });
}

// ------------------------------------------------------------------ controls

/**
 * One checkbox per method inside `box` (a fieldset; its legend is kept), `chosen` ticked.
 * metric: false disables the metric-only methods (none: it needs a metric prior); null/true
 * leaves them enabled.
 */
export function methodBoxes(box, chosen, metric) {
  for (const el of [...box.querySelectorAll("label")]) el.remove();
  for (const m of METHODS) {
    const label = document.createElement("label");
    const input = document.createElement("input");
    input.type = "checkbox";
    input.value = m;
    input.name = "method";
    input.checked = chosen.includes(m);
    if (methodInfo(m)?.metric_only && metric === false) {
      input.disabled = true;
      input.checked = false;
      label.title = "only for a metric prior (prior.json \"metric\": true)";
    } else {
      label.title = MASK_METHODS.includes(m) ? `${METHOD_LABELS[m]}: ${MASK_NOTE.slice(2)}` : METHOD_LABELS[m];
    }
    label.append(input, ` ${m}${MASK_METHODS.includes(m) ? " †" : ""}`);
    box.append(label);
  }
}

function renderMethodBoxes() {
  methodBoxes($("methods"), state.methods, state.metric);
}

function chosenMethods() {
  return [...$("methods").querySelectorAll("input:checked")].map((i) => i.value);
}

/** The page's request parameters (prior, methods, seed, use_mask, per-method options). */
/** Where this page was opened from, for the breadcrumb: "benchmark" (a dot of its plot:
 * Benchmark › Compare) or "" (the top bar, a link: just Compare). Kept by Prev / Next. */
const CAME_FROM = params.get("from") === "benchmark" ? "benchmark" : "";

function pageParams() {
  return {
    prior: state.prior, methods: state.methods.join(","), seed: String(state.seed),
    use_mask: state.useMask ? "true" : "false", ...methodOptionParams(chosenOptions()),
    from: CAME_FROM,
  };
}

/** The options of the chosen methods only. */
function chosenOptions() {
  return Object.fromEntries(Object.entries(state.options).filter(([m]) => state.methods.includes(m)));
}

function syncUrl() {
  history.replaceState(null, "", pageUrl("compare", state.stem, pageParams()));
  $("benchmark-link").href = `/benchmark?prior=${encodeURIComponent(state.prior)}`;
  // the annotation page (and its 3D link) keeps the prior and the first method's request
  const m = state.methods[0];
  $("annotate-link").href = pageUrl("annotate", state.stem, {
    prior: state.prior, method: m, seed: String(state.seed), use_mask: state.useMask ? "true" : "false",
    ...Object.fromEntries(Object.entries(state.options[m] || {}).map(([k, v]) => [`opt.${k}`, String(v)])),
  });
}

function readRequestControls() {
  const seed = Number.parseInt($("seed").value, 10);
  state.seed = Number.isFinite(seed) && seed >= 0 ? seed : 0;
  $("seed").value = String(state.seed);
  state.useMask = $("use-mask").checked;
}

async function run() {
  const methods = chosenMethods();
  if (!methods.length) { toast("Choose at least one method.", "info"); return; }
  state.methods = methods;
  state.prior = $("prior").value;
  readRequestControls();
  syncUrl();
  const id = ++state.runId;
  document.body.dataset.ready = "false";
  $("run").disabled = true;
  $("run-info").textContent = "aligning…";
  const t0 = performance.now();
  try {
    const res = await api(sampleUrl(state.stem, "/align"), {
      method: "POST",
      body: { prior: state.prior, methods, seed: state.seed, use_mask: state.useMask, options: chosenOptions() },
    });
    if (id !== state.runId) return;
    state.result = res;
    if (state.metric !== res.metric) { state.metric = res.metric; renderMethodBoxes(); }
    const split = $("sample-split");
    split.hidden = !res.split;
    split.textContent = res.split ? `${res.split} (sensor AbsRel ${fmt.rel(res.sensor_absrel)} on `
      + `${res.split_pixels} px, ${Math.round(100 * (res.sensor.glass_coverage ?? 0))} % of the glass read)` : "";
    split.title = `${res.sensor.definition || SENSOR_ABSREL}; decided on the ${res.split_pixels} pixels `
      + "with both a sensor reading and GT";
    const cached = res.methods.filter((m) => m.cached).length;
    $("run-info").textContent = `${res.width}×${res.height} px · ${res.glass_pixels} glass pixels · `
      + `${cached} of ${res.methods.length} from the cache · ${Math.round(performance.now() - t0)} ms`;
    const ignored = res.methods.filter((m) => m.use_mask && m.mask_used === false
      && methodInfo(m.method)?.fits !== false).map((m) => m.method);
    const info = $("request-info");
    info.textContent = `Seed ${res.seed} · ${maskStatement(res.use_mask)}`
      + (ignored.length ? ` · ignored by ${ignored.join(", ")} (too few valid pixels outside it)` : "")
      + (res.methods.some((m) => usesGlassMask(m.method)) ? ` · ${MASK_NOTE}` : "");
    info.dataset.useMask = res.use_mask ? "true" : "false";
    renderMetrics(res);
    await renderImages(res);
    if (id === state.runId) document.body.dataset.ready = "true";
  } catch (err) {
    $("run-info").textContent = err.message || String(err);
    showError(err);
    document.body.dataset.ready = "error";
  } finally {
    if (id === state.runId) $("run").disabled = false;
  }
}

async function go(direction) {
  try {
    const next = await neighbour(state.stem, direction);
    if (!next) { toast(direction > 0 ? "This is the last sample." : "This is the first sample.", "info", 2500); return; }
    location.assign(pageUrl("compare", next, pageParams()));
  } catch (err) { showError(err); }
}

async function main() {
  state.stem = stemFromLocation("compare");
  if (!state.stem) { // the top bar's Compare: the first accepted sample, else the first one
    const [acc, all] = await Promise.all([api("/api/samples?status=accepted&limit=1"),
                                          api("/api/samples?limit=1")]);
    const first = acc.items[0] || all.items[0];
    location.replace(first ? pageUrl("compare", first.stem, {}) : "/queue");
    return;
  }
  $("sample-stem").textContent = state.stem;
  $("crumb-from").hidden = CAME_FROM !== "benchmark";
  document.title = `GlassRecon · compare ${state.stem}`;
  $("annotate-link").href = pageUrl("annotate", state.stem, {});
  const [, detail] = await Promise.all([initHeader(), api(sampleUrl(state.stem))]);
  state.detail = detail;
  const priors = detail.priors || [];
  const select = $("prior");
  for (const p of priors) {
    const opt = document.createElement("option");
    opt.value = p;
    opt.textContent = p;
    select.append(opt);
  }
  renderMethodBoxes();
  $("seed").value = String(state.seed);
  $("use-mask").checked = state.useMask;
  $("use-mask").addEventListener("change", () => run());
  $("controls").addEventListener("submit", (e) => { e.preventDefault(); run(); });
  select.addEventListener("change", () => { state.metric = null; renderMethodBoxes(); run(); });
  $("prev-sample").addEventListener("click", () => go(-1));
  $("next-sample").addEventListener("click", () => go(1));
  window.addEventListener("keydown", (ev) => {
    if (ev.target instanceof HTMLInputElement || ev.target instanceof HTMLSelectElement) return;
    if (ev.key === "[") go(-1);
    if (ev.key === "]") go(1);
  });
  if (!priors.length) {
    $("run").disabled = true;
    $("run-info").textContent = "This sample has no precomputed prior (priors/NAME/STEM.npy): run `glassrecon prior` first.";
    document.body.dataset.ready = "true";
    return;
  }
  if (!priors.includes(state.prior)) {
    if (state.prior) toast(`Prior ${state.prior} has no values for this sample; showing ${priors[0]}.`, "info");
    state.prior = priors[0];
  }
  select.value = state.prior;
  await run();
}

// benchmark.js imports the helpers above; only the compare page runs the page
if (document.body.classList.contains("page-compare")) {
  window.glassrecon = { state, run };
  main().catch((err) => { showError(err); document.body.dataset.ready = "error"; });
}
