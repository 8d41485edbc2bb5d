// The alignment request in URLs: the same forms as glassrecon_core/request.py
// (AlignRequest.to_query / from_query). Every link between views carries the whole
// request, so the compare page, the 3D view and the benchmark align a prior the same way.
//
//   method=global&space=auto&seed=0&use_mask=false&opt.iterations=200
//
// Pages that compare several methods keep per-method options as opt.METHOD.NAME.

// The alignment methods are the server's registry (GET /api/meta `methods`: name, label,
// needs_mask, default, metric_only, mask statements, options' JSON Schema), read once when
// this module loads: no method list is kept here. Signed out (no meta), the lists are empty.

/** GET /api/meta, or null when it cannot be read (signed out, server away). */
async function readMeta() {
  try {
    const resp = await fetch("/api/meta", { credentials: "same-origin",
                                            headers: { Accept: "application/json" } });
    return resp.ok ? await resp.json() : null;
  } catch {
    return null;
  }
}

// One read per page: api.js's meta() takes this same answer (globalThis.glassreconMeta).
const META = await (globalThis.glassreconMeta ??= readMeta());
/** The registered methods, in the server's order (GET /api/meta `methods`). */
export const METHOD_INFO = Object.freeze((META && META.methods) || []);
const BY_NAME = new Map(METHOD_INFO.map((m) => [m.name, m]));
export const METHOD_NAMES = METHOD_INFO.map((m) => m.name);
/** The method of a request that names none (GET /api/meta `default_method`). */
export const DEFAULT_METHOD = (META && META.default_method) || null;
/** The methods a benchmark or compare runs by default (each method's `default` flag). */
export const DEFAULT_METHODS = METHOD_INFO.filter((m) => m.default).map((m) => m.name);
/** Each method's name for people (its label). */
export const METHOD_LABELS = Object.fromEntries(METHOD_INFO.map((m) => [m.name, m.label || m.name]));
/**
 * Methods that always use the glass mask (the paper's methods do not), marked † in every
 * table (planes: its use_mask says only whether its robust fit leaves the glass pixels out).
 */
export const MASK_METHODS = METHOD_INFO.filter((m) => m.needs_mask).map((m) => m.name);
export const MASK_NOTE = (META && META.mask_note) || "† uses the glass mask";
/** True for a method that always uses the glass mask. */
export function usesGlassMask(method) { return MASK_METHODS.includes(method); }
/** The method's entry of GET /api/meta (undefined when it is not registered). */
export function methodInfo(method) { return BY_NAME.get(method); }
export const OPTION_PREFIX = (META && META.option_prefix) || "opt.";
const TRUE = ["true", "1", "yes", "on"];

/** An option value from its text: integers, numbers, true/false, none, else the word. */
export function optionValue(text) {
  const t = String(text).trim();
  if (/^-?\d+$/.test(t)) return Number.parseInt(t, 10);
  if (t !== "" && Number.isFinite(Number(t))) return Number(t);
  if (t === "true" || t === "false") return t === "true";
  if (t === "none" || t === "null") return null;
  return t;
}

function optionText(v) {
  if (v === null || v === undefined) return "none";
  if (typeof v === "boolean") return v ? "true" : "false";
  return String(v);
}

/**
 * The request of URL parameters (URLSearchParams or its string). `method` wins over the
 * query's. Unknown values are kept as given: the server validates and names the field.
 */
export function requestFromParams(params, { method = null } = {}) {
  const p = params instanceof URLSearchParams ? params : new URLSearchParams(params);
  const options = {};
  for (const [k, v] of p) {
    if (k.startsWith(OPTION_PREFIX) && !k.slice(OPTION_PREFIX.length).includes(".")) {
      options[k.slice(OPTION_PREFIX.length)] = optionValue(v);
    }
  }
  const seed = Number.parseInt(p.get("seed") ?? "0", 10);
  return {
    method: method || p.get("method") || DEFAULT_METHOD,
    space: p.get("space") || "auto",
    seed: Number.isFinite(seed) ? seed : 0,
    use_mask: TRUE.includes(String(p.get("use_mask") ?? "false").toLowerCase()),
    options,
  };
}

/** [key, value] pairs in the canonical order: method, space, seed, use_mask, opt.* by name. */
export function requestPairs(req) {
  const pairs = [["method", req.method], ["space", req.space || "auto"], ["seed", String(req.seed ?? 0)],
    ["use_mask", req.use_mask ? "true" : "false"]];
  for (const name of Object.keys(req.options || {}).sort()) {
    pairs.push([OPTION_PREFIX + name, optionText(req.options[name])]);
  }
  return pairs;
}

/** The 3D view of `stem` with `prior` aligned as `req` says (as the server's links). */
export function viewerUrl(stem, prior, req) {
  const params = new URLSearchParams({ stem });
  if (prior && req) {
    params.set("prior", prior);
    for (const [k, v] of requestPairs(req)) params.set(k, v);
  } else if (prior) {
    params.set("prior", prior);
  }
  return `/viser/?${params}`;
}

/**
 * The 3D view link of a page opened with `search` (its location.search): the page's own
 * prior and request travel on (compare -> annotate -> 3D keeps them); without a prior,
 * the sample alone.
 */
export function viewerUrlFromPage(stem, search) {
  const p = new URLSearchParams(search);
  const prior = p.get("prior");
  return prior ? viewerUrl(stem, prior, requestFromParams(p)) : viewerUrl(stem, null, null);
}

/** The request parameters of `search` (prior included) as an object for pageUrl(). */
export function carriedParams(search) {
  const p = new URLSearchParams(search);
  const out = {};
  for (const [k, v] of p) {
    if (k === "prior" || k === "method" || k === "space" || k === "seed" || k === "use_mask"
        || k.startsWith(OPTION_PREFIX)) out[k] = v;
  }
  return out;
}

/** Per-method options of a page URL: opt.METHOD.NAME=VALUE -> {METHOD: {NAME: value}}. */
export function methodOptions(params) {
  const p = params instanceof URLSearchParams ? params : new URLSearchParams(params);
  const out = {};
  for (const [k, v] of p) {
    if (!k.startsWith(OPTION_PREFIX)) continue;
    const rest = k.slice(OPTION_PREFIX.length);
    const dot = rest.indexOf(".");
    if (dot <= 0) continue;
    const m = rest.slice(0, dot);
    (out[m] ||= {})[rest.slice(dot + 1)] = optionValue(v);
  }
  return out;
}

/** opt.METHOD.NAME pairs of per-method options (sorted), for page URLs. */
export function methodOptionParams(options) {
  const out = {};
  for (const m of Object.keys(options || {}).sort()) {
    for (const name of Object.keys(options[m]).sort()) {
      out[`${OPTION_PREFIX}${m}.${name}`] = optionText(options[m][name]);
    }
  }
  return out;
}

/**
 * How the glass mask took part, in the words of `method` (GET /api/meta: each method's
 * mask_statements, and the plain ones for no method): `useMask` requested, `used` whether
 * the aligner used it (false: it ignored a mask that left too few pixels).
 */
export function maskStatement(useMask, used = null, method = null) {
  const info = method ? BY_NAME.get(method) : null;
  const w = (info && info.mask_statements) || (META && META.mask_statements) || {};
  if (!useMask) return w.blind;
  return used === false ? w.ignored : w.used;
}
