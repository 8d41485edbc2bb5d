// The annotate page's background image: RGB, raw sensor depth, ground truth, completed depth
// or a prior (colour-mapped PNGs from the API), its colour bar, and the B key's cycle.

import { ApiError } from "./api.js";
import { drawColorbar, rangeFromHeaders } from "./colorbar.js";

const $ = (id) => document.getElementById(id);

const LABELS = { rgb: "RGB", raw: "Raw sensor depth", gt: "Ground-truth depth", completed: "Completed depth" };

export class Backgrounds {
  /** ctx: {store (stem, detail, version), view (getter), api, sampleUrl, toast, showError}. */
  constructor(ctx) {
    this.ctx = ctx;
    this.cache = new Map(); // kind -> {bitmap, range}
    this.kind = "rgb";
  }

  async _load(url) {
    const resp = await this.ctx.api(url, { raw: true });
    const blob = await resp.blob();
    return { bitmap: await createImageBitmap(blob), range: rangeFromHeaders(resp) };
  }

  kinds() {
    const detail = this.ctx.store.detail;
    const kinds = ["rgb", "raw"];
    if (detail.has_gt || this.ctx.store.version > 0) kinds.push("gt");
    if (detail.has_completed) kinds.push("completed");
    for (const p of detail.priors || []) kinds.push(`prior-${p}`);
    return kinds;
  }

  url(kind) {
    const { stem, detail } = this.ctx.store;
    if (kind === "rgb") return detail.urls?.rgb || this.ctx.sampleUrl(stem, "/rgb.png");
    return this.ctx.sampleUrl(stem, `/depth/${encodeURIComponent(kind)}.png`);
  }

  async loadRgb() {
    this.cache.set("rgb", await this._load(this.url("rgb")));
    this.ctx.view.invalidate();
  }

  async show(kind, { reload = false } = {}) {
    this.kind = kind;
    $("background").value = kind;
    let entry = this.cache.get(kind);
    if (!entry || reload) {
      try {
        entry = await this._load(this.url(kind));
      } catch (err) {
        if (err instanceof ApiError && err.status === 404) this.ctx.toast(`${LABELS[kind] || kind}: ${err.detail}`, "info");
        else this.ctx.showError(err);
        if (kind !== "rgb") await this.show("rgb");
        return;
      }
      this.cache.set(kind, entry);
    }
    if (this.kind !== kind) return; // switched meanwhile
    const box = $("colorbar-box");
    if (kind !== "rgb" && entry.range) {
      const invert = entry.range.unit === "disparity";
      const name = LABELS[kind] || `Prior ${kind.slice(6)}`;
      // label first, then show: the box never appears with a stale label
      $("colorbar-unit").textContent = `${name}, ${entry.range.unit === "m" ? "m" : entry.range.unit}`;
      box.hidden = false;
      await drawColorbar($("colorbar"), entry.range, { invert });
    } else {
      box.hidden = true;
    }
    this.ctx.view.invalidate();
  }

  fillSelect() {
    const sel = $("background");
    sel.replaceChildren();
    for (const kind of this.kinds()) {
      const opt = document.createElement("option");
      opt.value = kind;
      opt.textContent = LABELS[kind] || `Prior: ${kind.slice(6)}`;
      sel.append(opt);
    }
    sel.value = this.kind;
  }

  cycle() {
    const kinds = [...$("background").options].map((o) => o.value);
    this.show(kinds[(kinds.indexOf(this.kind) + 1) % kinds.length]);
  }

  /** After a save: the server regenerated this sample's ground truth. */
  groundTruthChanged() {
    this.cache.delete("gt");
    if (![...$("background").options].some((o) => o.value === "gt")) this.fillSelect();
    if (this.kind === "gt") this.show("gt", { reload: true });
  }

  drawImage(ctx) {
    const bg = this.cache.get(this.kind) || this.cache.get("rgb");
    if (bg) ctx.drawImage(bg.bitmap, 0, 0);
  }

  wire() { $("background").addEventListener("change", (e) => this.show(e.target.value)); }
}
