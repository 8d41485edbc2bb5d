// The annotate page's tools: one registry that knows every tool, builds the tool bar and
// the help dialog's tool rows from them, switches the active tool (by key or button) and
// routes the canvas's events to it. docs/design.md, "Adding an annotation tool".
//
// A tool is a plain object (every member but name, key and label optional):
//   name, key (one lower-case letter), label (tool-bar text), title (tool-bar tooltip),
//   cursor (CSS cursor on the canvas), help: [[keys, what], ...] (rows of the help table),
//   edits: true when the tool changes the annotation (off while the sample is read-only),
//   panel: id of the element shown only while the tool is active,
//   unavailable(): a reason (string) when it cannot be chosen now, else "",
//   activate(), deactivate(),
//   hit(u, v, x, y) -> handle | null   a press on something the tool drags,
//   down(handle, ev), drag(handle, u, v, ev), up(handle, u, v, ev, {moved, cancelled}),
//   click(u, v, ev), contextMenu(u, v, handle, ev), hover(u, v) (u === null: left the image),
//   drawImage(ctx, view) in image pixels, draw(ctx, view) in screen pixels,
//   onKey(ev) -> true when it used the key (the page's one keyboard handler asks it first).

const $ = (id) => document.getElementById(id);

export class ToolRegistry {
  /** ctx: {store, toast, info}. The store holds `tool`, `editable` and `readonlyReason`. */
  constructor(ctx) {
    this.ctx = ctx;
    this.tools = new Map();
    this.listeners = new Set();
  }

  register(tool) {
    if (!tool.name || !tool.key || !tool.label) throw new Error("a tool needs name, key and label");
    if (this.tools.has(tool.name)) throw new Error(`tool ${tool.name} registered twice`);
    if (this.byKey(tool.key)) throw new Error(`key ${tool.key} is taken by tool ${this.byKey(tool.key).name}`);
    this.tools.set(tool.name, tool);
    return tool;
  }

  get list() { return [...this.tools.values()]; }

  get(name) { return this.tools.get(name) || null; }

  byKey(key) { return this.list.find((t) => t.key === key) || null; }

  get active() { return this.get(this.ctx.store.tool); }

  onChange(fn) { this.listeners.add(fn); return () => this.listeners.delete(fn); }

  /** Why `tool` cannot be chosen now ("" when it can). */
  reason(tool) {
    if (tool.edits && !this.ctx.store.editable) return this.ctx.store.readonlyReason || "Read-only.";
    return tool.unavailable ? tool.unavailable() : "";
  }

  /** Make `name` the active tool; false (and a toast saying why) when it cannot be. */
  activate(name, { quiet = false } = {}) {
    const tool = this.get(name);
    if (!tool) return false;
    const why = this.reason(tool);
    if (why) { // read-only: the disabled button's tooltip and the status line say why, no toast
      if (tool.edits && !this.ctx.store.editable) this.ctx.info?.(why);
      else if (!quiet) this.ctx.toast(why, "info", 6000);
      return false;
    }
    const old = this.active;
    if (old && old !== tool) old.deactivate?.();
    this.ctx.store.set({ tool: name });
    tool.activate?.();
    document.body.dataset.tool = name;
    $("view")?.style.setProperty("--tool-cursor", tool.cursor || "crosshair"); // app.css
    this.renderToolbar();
    for (const fn of this.listeners) fn(tool);
    return true;
  }

  // ---------------------------------------------------------------- tool bar and help

  /** One button per tool, first in `container` (before the tools' panels). */
  buildToolbar(container) {
    const first = container.firstChild;
    for (const tool of this.list) {
      const b = document.createElement("button");
      b.type = "button";
      b.dataset.tool = tool.name;
      b.dataset.key = tool.key;
      b.setAttribute("aria-pressed", "false");
      b.textContent = tool.label;
      b.addEventListener("click", () => this.activate(tool.name));
      container.insertBefore(b, first);
    }
    this.renderToolbar();
  }

  /** Pressed state, disabled state with its reason, and the active tool's panel. */
  renderToolbar() {
    const active = this.ctx.store.tool;
    for (const tool of this.list) {
      const b = document.querySelector(`#mask-tools [data-tool='${tool.name}']`);
      if (b) {
        const why = this.reason(tool);
        b.setAttribute("aria-pressed", String(tool.name === active));
        b.classList.toggle("unavailable", !!why);
        b.disabled = !!tool.edits && !this.ctx.store.editable; // read-only; an unavailable tool says why on click
        b.title = why ? `${tool.label.replace(/^\W+\s*/, "")} (${tool.key.toUpperCase()}): ${why}`
          : `${tool.title || tool.label} `.trim();
      }
    }
    const shown = this.get(active)?.panel; // a panel may be shared (brush and eraser: Size)
    for (const tool of this.list) if (tool.panel && $(tool.panel)) $(tool.panel).hidden = tool.panel !== shown;
  }

  /** The help table's rows of the tools: each tool's key and what it does, then its own rows. */
  helpRows() {
    const rows = [];
    for (const tool of this.list) {
      const what = (tool.title || tool.label).replace(/^[^:]*:\s*/, "");
      rows.push([tool.key.toUpperCase(), `${tool.name} tool: ${what}`]);
      for (const row of tool.help || []) rows.push(row);
    }
    return rows;
  }

  buildHelp(tbody) {
    tbody.replaceChildren();
    for (const [keys, what] of this.helpRows()) {
      const tr = document.createElement("tr");
      const th = document.createElement("th");
      th.textContent = keys;
      const td = document.createElement("td");
      td.textContent = what;
      tr.append(th, td);
      tbody.append(tr);
    }
  }

  // ---------------------------------------------------------------- keys

  /** The active tool's keys first, then the tool keys. True when the key was used. */
  onKey(ev) {
    const tool = this.active;
    if (tool?.onKey && tool.onKey(ev)) return true;
    if (ev.ctrlKey || ev.metaKey || ev.altKey || ev.shiftKey || ev.key.length !== 1) return false;
    const next = this.byKey(ev.key.toLowerCase());
    if (!next) return false;
    this.activate(next.name);
    return true;
  }

  // ---------------------------------------------------------------- canvas

  /** The CanvasView delegate: the page's layers (`layers`: drawImage, draw, hover,
   * viewChanged) under the active tool, which gets the presses, drags and clicks. */
  delegate(layers) {
    const reg = this;
    const tool = () => reg.active || {};
    return {
      drawImage(ctx, view) { layers.drawImage?.(ctx, view); tool().drawImage?.(ctx, view); },
      draw(ctx, view) { layers.draw?.(ctx, view); tool().draw?.(ctx, view); },
      hit(u, v, x, y) { return tool().hit?.(u, v, x, y) ?? null; },
      dragStart(h, ev) { tool().down?.(h, ev); },
      drag(h, u, v, ev) { tool().drag?.(h, u, v, ev); },
      dragEnd(h, u, v, ev, info) { tool().up?.(h, u, v, ev, info); },
      click(u, v, ev) { tool().click?.(u, v, ev); },
      contextMenu(u, v, h, ev) { tool().contextMenu?.(u, v, h, ev); },
      hover(u, v, x, y) { layers.hover?.(u, v, x, y); tool().hover?.(u, v, x, y); },
      viewChanged(view) { layers.viewChanged?.(view); },
    };
  }
}
