// The compare page's cursor: hovering any map marks the same pixel on every map and shows,
// on each, its value there with units (depth in meters, relative error in % of the GT,
// the prior in its own units). The values come from POST /api/samples/{stem}/values, one
// request in flight at a time (the latest pixel wins); the marks move at once.

function fmtM(x) { return x == null ? null : `${x.toFixed(3)} m`; }

/** The text of one tile at a pixel, from the values answer `d`. */
export function tileText(kind, method, d) {
  const m = method ? d.methods[method] : null;
  switch (kind) {
    case "rgb": return `u ${d.u}, v ${d.v}${d.glass ? ` · glass ${d.glass}` : " · not glass"}`;
    case "raw": return fmtM(d.raw_m) ?? "no sensor reading";
    case "gt": return fmtM(d.gt_m) ?? "no ground truth here";
    case "prior": return d.prior.value == null ? "no value"
      : `${d.prior.value.toPrecision(4)} (relative ${d.prior.space})`;
    case "aligned": return !m ? "—" : m.message ? m.message : fmtM(m.depth_m) ?? "no value";
    case "error":
      if (!m || m.error == null) return "no ground truth here";
      return `${(100 * m.error).toFixed(1)} %`
        + (m.depth_m == null ? " (no value: a miss)" : ` (${m.depth_m.toFixed(3)} m vs GT ${d.gt_m.toFixed(3)} m)`);
    default: return "";
  }
}

/**
 * Wire the tiles under `root` (figure.tile[data-kind] > .img-wrap). opts: width, height
 * (image pixels), request() -> the align request body, url: the values endpoint.
 * Sets root.dataset.probe = "u,v" once every tile shows that pixel's values.
 */
export function attachProbe(root, { width, height, request, url }) {
  const tiles = [...root.querySelectorAll("figure.tile")].map((fig) => {
    const wrap = fig.querySelector(".img-wrap");
    let mark = wrap.querySelector(".probe-mark");
    if (!mark) {
      mark = document.createElement("div");
      mark.className = "probe-mark";
      mark.hidden = true;
      wrap.append(mark);
    }
    let value = wrap.querySelector(".probe-value");
    if (!value) {
      value = document.createElement("div");
      value.className = "probe-value";
      value.hidden = true;
      wrap.append(value);
    }
    return { fig, wrap, mark, value, kind: fig.dataset.kind, method: fig.dataset.method || null };
  });
  let busy = false;
  let pending = null;
  let shown = null;

  function place(u, v) {
    for (const t of tiles) {
      t.mark.hidden = false;
      t.mark.style.left = `${(100 * (u + 0.5)) / width}%`;
      t.mark.style.top = `${(100 * (v + 0.5)) / height}%`;
    }
  }

  function clear() {
    pending = null;
    shown = null;
    delete root.dataset.probe;
    for (const t of tiles) { t.mark.hidden = true; t.value.hidden = true; }
  }

  async function fetchValues(u, v) {
    busy = true;
    try {
      const resp = await fetch(url, {
        method: "POST", credentials: "same-origin",
        headers: { "Content-Type": "application/json", Accept: "application/json" },
        body: JSON.stringify({ ...request(), u, v }),
      });
      if (!resp.ok) return;
      const d = await resp.json();
      if (!shown || shown.u !== u || shown.v !== v) return; // the cursor left or moved on
      for (const t of tiles) {
        t.value.textContent = tileText(t.kind, t.method, d);
        t.value.hidden = false;
      }
      root.dataset.probe = `${u},${v}`;
    } catch (err) { console.warn("compare: no values under the cursor:", err); } finally {
      busy = false;
      if (pending) { const p = pending; pending = null; fetchValues(p.u, p.v); }
    }
  }

  function at(ev, wrap) {
    const r = wrap.getBoundingClientRect();
    const u = Math.floor(((ev.clientX - r.left) / r.width) * width);
    const v = Math.floor(((ev.clientY - r.top) / r.height) * height);
    if (u < 0 || v < 0 || u >= width || v >= height) return null;
    return { u, v };
  }

  for (const t of tiles) {
    t.wrap.addEventListener("pointermove", (ev) => {
      const p = at(ev, t.wrap);
      if (!p) { clear(); return; }
      if (shown && shown.u === p.u && shown.v === p.v) return;
      shown = p;
      delete root.dataset.probe;
      place(p.u, p.v);
      if (busy) pending = p; else fetchValues(p.u, p.v);
    });
    t.wrap.addEventListener("pointerleave", clear);
  }
  return { tiles: tiles.length };
}
