// The alignment request in URLs: the same forms as glassrecon_core/request.py
// (AlignRequest.to_query / from_query). Every link between views carries the whole
// request, so the compare page, the 3D view and the benchmark align a prior the same way.
//
//   method=global&space=auto&seed=0&use_mask=false&opt.iterations=200
//
// Pages that compare several methods keep per-method options as opt.METHOD.NAME.

export const METHOD_NAMES = ["global", "local", "robust", "none", "planes"];
/**
 * Methods that always use the glass mask (the paper's methods do not), marked † in every
 * table: planes replaces the depth inside each confident pane by its suggested plane; its
 * use_mask says only whether its robust fit leaves the glass pixels out.
 */
export const MASK_METHODS = ["planes"];
export const MASK_NOTE = "† uses the glass mask (the paper's methods do not)";
/** True for a method that always uses the glass mask. */
export function usesGlassMask(method) { return MASK_METHODS.includes(method); }
export const OPTION_PREFIX = "opt.";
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
    method: method || p.get("method") || "robust",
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
 * How the glass mask took part (the core's mask_statement wording). `method` planes (a
 * method that always uses the mask): the pane planes use it, useMask / used describe its
 * robust fit.
 */
export function maskStatement(useMask, used = null, method = null) {
  if (method && usesGlassMask(method)) {
    const fit = !useMask ? "robust fit blind"
      : used === false ? "robust fit: mask given but not used (too few valid pixels outside it)"
        : "robust fit leaves glass pixels out";
    return `† glass mask used by the pane planes (${fit})`;
  }
  if (method === "none") return "no fit (the metric prior as is): the glass mask takes no part";
  if (!useMask) return "glass mask not used (blind, as published)";
  if (used === false) return "glass mask given but not used (too few valid pixels outside it)";
  return "glass mask used (glass pixels left out of the fit)";
}
