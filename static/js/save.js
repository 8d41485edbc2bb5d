// The annotate page's one save path: autosave (debounced after each edit), Save, Enter,
// Submit and leaving the sample all call `save()`, which PUTs the mask (when it changed)
// and then the points with the one version counter of the page store (`version`; each
// PUT sends it and stores the answer's). A 409 (someone saved first) opens the conflict
// dialog; autosave waits until it is resolved.

import { ApiError } from "./api.js";
import { formatDateTime } from "./format.js";

const SAVE_DELAY_MS = 1200;
const SAVE_MAX_WAIT_MS = 5000;

const $ = (id) => document.getElementById(id);

const SAVE_TEXT = {
  saved: "Saved", unsaved: "Unsaved changes", saving: "Saving…",
  conflict: "Conflict: not saved", error: "Save failed",
};

export class Saver {
  /**
   * ctx: {store, masks, api, sampleUrl, toast, showError, bodyInstances(), setStatus(status),
   * maskSaved(resp), saved(), submitted(), reload()}. The store holds stem, model, version,
   * status, editable.
   */
  constructor(ctx) {
    this.ctx = ctx;
    this.store = ctx.store;
    this.savedKey = "[]";
    this.saving = false;
    this.pending = null;
    this.timer = 0;
    this.dirtySince = 0; // performance.now() of the first edit not yet sent
    this.conflict = null;
    this.error = null;
  }

  /** The points as saved (after a load or reload). */
  markLoaded() { this.savedKey = this.store.model.key(); }

  get pointsDirty() { return this.store.model.key() !== this.savedKey; }

  state() {
    if (this.conflict) return "conflict";
    if (this.saving) return "saving";
    if (this.error) return "error";
    return !this.pointsDirty && !this.ctx.masks.dirty ? "saved" : "unsaved";
  }

  /** Whether leaving the page now would lose something. */
  get unsafe() {
    if (!this.store.model || !this.store.editable) return false;
    return ["unsaved", "saving", "conflict", "error"].includes(this.state());
  }

  render() {
    const el = $("save-state");
    const s = this.store.editable ? this.state() : "readonly";
    el.dataset.state = s;
    // a failed save always says why (the reason is in the text, not only in its tooltip)
    el.textContent = s === "readonly" ? "Read-only" : s === "error" ? `${SAVE_TEXT[s]}: ${this.error}` : SAVE_TEXT[s];
    if (s === "error") el.title = `Save failed: ${this.error}. Press Enter to retry.`;
    else if (s === "conflict") el.title = "This sample was saved elsewhere meanwhile (another tab or user): press Enter or Save to choose which version to keep";
    else if (s === "saved" && this.store.version) el.title = `Saved as version ${this.store.version}`;
    else el.title = "Autosave state: changes are saved a moment after each edit";
  }

  /** Autosave: debounced, but never more than SAVE_MAX_WAIT_MS after the first unsaved edit. */
  schedule() {
    clearTimeout(this.timer);
    if (!this.store.editable || this.conflict) return;
    const now = performance.now();
    if (!this.dirtySince) this.dirtySince = now;
    const delay = Math.max(0, Math.min(SAVE_DELAY_MS, this.dirtySince + SAVE_MAX_WAIT_MS - now));
    this.timer = setTimeout(() => this.save(), delay);
  }

  /** Save now. submit: true marks it labeled (ready for review); null keeps a labeled sample labeled. */
  async save({ submit = null } = {}) {
    clearTimeout(this.timer);
    const { store, ctx } = this;
    if (!store.editable) return false;
    if (this.conflict) { // still undecided: ask again
      if (!$("conflict-dialog").open) $("conflict-dialog").showModal();
      return false;
    }
    if (this.saving) { this.pending = { submit }; return false; }
    const key = store.model.key();
    const instances = ctx.bodyInstances();
    this.dirtySince = 0;
    const wantSubmit = submit === null ? store.status === "labeled" : submit;
    this.saving = true;
    this.render();
    try {
      // the mask first (the clicks may name instances it creates); both advance the version
      if (ctx.masks.dirty) {
        const { body, saving } = await ctx.masks.requestBody();
        const resp = await this._put("/mask", body);
        ctx.setStatus(resp.status);
        await ctx.masks.afterSave(saving);
        ctx.maskSaved(resp);
      }
      if (key !== this.savedKey || submit !== null || !ctx.masks.model) {
        const resp = await this._put("/annotation", { instances, submit: wantSubmit });
        ctx.setStatus(resp.status);
      }
      this.savedKey = key;
      this.error = null;
      ctx.saved();
      if (wantSubmit && submit === true) ctx.submitted();
      return true;
    } catch (err) {
      if (err instanceof ApiError && err.status === 409) {
        this.showConflict(err);
      } else {
        this.error = err.message;
        ctx.showError(err);
      }
      return false;
    } finally {
      this.saving = false;
      this.render();
      const pending = this.pending;
      this.pending = null;
      if (pending && !this.conflict) this.save(pending);
      else if (!this.conflict && !this.error && this.state() === "unsaved") this.schedule();
    }
  }

  /** One versioned PUT: sends the store's version, keeps the answer's. */
  async _put(path, body) {
    const resp = await this.ctx.api(this.ctx.sampleUrl(this.store.stem, path), {
      method: "PUT", body: { version: this.store.version, ...body },
    });
    this.store.set({ version: resp.version });
    return resp;
  }

  // ---------------------------------------------------------------- conflicts

  showConflict(err) {
    const body = err.body || {};
    const current = body.current || null;
    this.conflict = { current, version: body.current_version ?? null };
    const user = this.store.user;
    const who = current && current.updated_by ? current.updated_by : "someone";
    const when = current && current.updated_at ? formatDateTime(current.updated_at) : "";
    const mine = who === user.name;
    $("conflict-title").textContent = `This sample was saved elsewhere (another tab or user: ${who})`;
    $("conflict-text").textContent = current
      ? `${mine ? `You (${who}), in another tab or window,` : who} saved ${this.store.stem} `
        + `${when ? "at " + when + " " : ""}(version ${current.version}) `
        + `after this page opened it at version ${this.store.version}.`
      : err.detail;
    $("conflict-mine").disabled = !current; // e.g. accepted meanwhile: nothing to overwrite
    const dlg = $("conflict-dialog");
    if (!dlg.open) dlg.showModal();
    this.render();
  }

  async resolve(choice) {
    const c = this.conflict;
    $("conflict-dialog").close();
    $("view").focus({ preventScroll: true }); // keys go to the page again, not the hidden button
    if (!c || choice === "later") { this.render(); return; }
    this.conflict = null;
    if (choice === "theirs") {
      await this.ctx.reload();
      this.ctx.toast("Loaded the saved version; your edits were discarded.", "info", 4000);
    } else {
      this.store.set({ version: c.version ?? this.store.version });
      await this.save();
    }
    this.render();
  }

  wire() {
    $("conflict-theirs").addEventListener("click", () => this.resolve("theirs"));
    $("conflict-mine").addEventListener("click", () => this.resolve("mine"));
    $("conflict-later").addEventListener("click", () => this.resolve("later"));
    $("conflict-dialog").addEventListener("cancel", (e) => { e.preventDefault(); this.resolve("later"); });
    window.addEventListener("beforeunload", (ev) => {
      if (this.unsafe) { ev.preventDefault(); ev.returnValue = ""; }
    });
  }
}
