// A zoomable, pannable canvas showing one image (plus layers) in image pixel coordinates.
//
// Image pixel (u, v) — u column, v row — has its centre at integer coordinates and
// covers [u - 0.5, u + 0.5]. Screen (CSS pixel, relative to the canvas) position of a
// pixel centre: x = ox + scale * (u + 0.5), y = oy + scale * (v + 0.5).
//
// Interaction: wheel zooms about the cursor; dragging empty space (or anything with
// Space held, or with the middle button) pans; the delegate decides what a press on
// its content does (e.g. start moving a point) and receives clicks, hover and
// right-clicks in image coordinates (a pointer up to EDGE_SLOP_PX outside the image is
// clamped onto its border first). Drawing is batched per animation frame.

const MIN_ZOOM_FACTOR = 0.25; // of the fit-to-view scale
const MAX_SCALE = 40;
const CLICK_SLOP_PX = 4;
/** A press or click this many screen pixels outside the image lands on its border (as in
 * CVAT): a vertex on the image's edge, a point on its first or last pixel. */
export const EDGE_SLOP_PX = 8;

export class CanvasView {
  /**
   * canvas: HTMLCanvasElement sized by CSS. delegate: {draw(ctx, view) in screen space,
   * drawImage(ctx, view) in image space, hit(u, v, x, y) -> handle|null,
   * click(u, v, ev), dragStart(handle, ev), drag(handle, u, v, ev), dragEnd(handle, u, v, ev),
   * contextMenu(u, v, handle, ev), hover(u, v, x, y) / hover(null), viewChanged(view)}.
   * keys: false when the page's own keyboard handler calls keyDown / keyUp.
   */
  constructor(canvas, delegate, { keys = true } = {}) {
    this.ownKeys = keys;
    this.canvas = canvas;
    this.delegate = delegate;
    this.ctx = canvas.getContext("2d");
    this.imageWidth = 1;
    this.imageHeight = 1;
    this.scale = 1;
    this.ox = 0;
    this.oy = 0;
    this.cursor = null; // {x, y} screen
    this.spaceDown = false;
    this.gesture = null;
    this.fitted = true;
    this._frame = 0;
    this.linked = [];
    this._bind();
    this._resizeObserver = new ResizeObserver(() => this.resize());
    this._resizeObserver.observe(canvas);
    this.resize();
  }

  setImageSize(width, height) {
    this.imageWidth = width;
    this.imageHeight = height;
    this.fit();
  }

  // ---------------------------------------------------------------- geometry

  get cssWidth() { return this.canvas.clientWidth || 1; }
  get cssHeight() { return this.canvas.clientHeight || 1; }

  fitScale() {
    return Math.min(this.cssWidth / this.imageWidth, this.cssHeight / this.imageHeight);
  }

  fit() {
    this.scale = this.fitScale();
    this.ox = (this.cssWidth - this.imageWidth * this.scale) / 2;
    this.oy = (this.cssHeight - this.imageHeight * this.scale) / 2;
    this.fitted = true;
    this._changed();
  }

  /** Screen position (CSS px, canvas-relative) of the centre of pixel (u, v). */
  toScreen(u, v) {
    return { x: this.ox + this.scale * (u + 0.5), y: this.oy + this.scale * (v + 0.5) };
  }

  /** Continuous image coordinates of a screen position (pixel centres at integers). */
  toImage(x, y) {
    return { u: (x - this.ox) / this.scale - 0.5, v: (y - this.oy) / this.scale - 0.5 };
  }

  /** Image coordinates of a screen position; within EDGE_SLOP_PX outside the image they are
   * clamped onto its outer edge (-0.5 .. width - 0.5), farther out they are left as they are. */
  toImageNear(x, y) {
    const p = this.toImage(x, y);
    const slop = EDGE_SLOP_PX / this.scale;
    const lo = -0.5, hu = this.imageWidth - 0.5, hv = this.imageHeight - 0.5;
    if (p.u < lo - slop || p.v < lo - slop || p.u > hu + slop || p.v > hv + slop) return p;
    return { u: Math.min(hu, Math.max(lo, p.u)), v: Math.min(hv, Math.max(lo, p.v)) };
  }

  /** The pixel under a screen position (the border's within EDGE_SLOP_PX), or null outside the image. */
  pixelAt(x, y) {
    const p = this.toImage(x, y), q = this.toImageNear(x, y);
    if (p.u !== q.u || p.v !== q.v) { // within the slop: the border pixel
      return { u: Math.min(this.imageWidth - 1, Math.max(0, Math.round(q.u))),
               v: Math.min(this.imageHeight - 1, Math.max(0, Math.round(q.v))) };
    }
    const u = Math.round(p.u), v = Math.round(p.v);
    if (u < 0 || v < 0 || u >= this.imageWidth || v >= this.imageHeight) return null;
    return { u, v };
  }

  /** Viewport (client) coordinates of pixel (u, v): for tests and tooltips. */
  clientPoint(u, v) {
    const r = this.canvas.getBoundingClientRect();
    const s = this.toScreen(u, v);
    return { x: r.left + s.x, y: r.top + s.y };
  }

  zoomAt(x, y, factor) {
    const minScale = this.fitScale() * MIN_ZOOM_FACTOR;
    const next = Math.min(MAX_SCALE, Math.max(minScale, this.scale * factor));
    const k = next / this.scale;
    this.ox = x - (x - this.ox) * k;
    this.oy = y - (y - this.oy) * k;
    this.scale = next;
    this.fitted = false;
    this._changed();
  }

  zoomBy(factor) { this.zoomAt(this.cssWidth / 2, this.cssHeight / 2, factor); }

  panBy(dx, dy) {
    this.ox += dx;
    this.oy += dy;
    this.fitted = false;
    this._changed();
  }

  /** Copy this view's zoom and pan to other views (same image size), and keep them so. */
  link(other) {
    this.linked.push(other);
    other.linked.push(this);
  }

  _changed(fromLink = false) {
    if (!fromLink) {
      for (const other of this.linked) {
        other.scale = this.scale; other.ox = this.ox; other.oy = this.oy; other.fitted = this.fitted;
        other._changed(true);
      }
    }
    this.delegate.viewChanged?.(this);
    this.invalidate();
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(this.cssWidth * dpr));
    const h = Math.max(1, Math.round(this.cssHeight * dpr));
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
    }
    if (this.fitted) this.fit();
    else this.invalidate();
  }

  // ---------------------------------------------------------------- drawing

  invalidate() {
    if (this._frame) return;
    this._frame = requestAnimationFrame(() => {
      this._frame = 0;
      this.render();
    });
  }

  render() {
    const ctx = this.ctx;
    const dpr = window.devicePixelRatio || 1;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    ctx.setTransform(dpr * this.scale, 0, 0, dpr * this.scale, dpr * this.ox, dpr * this.oy);
    ctx.imageSmoothingEnabled = this.scale < 2;
    this.delegate.drawImage?.(ctx, this);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    this.delegate.draw?.(ctx, this);
  }

  /** Full-size crosshair lines through the cursor (screen space). */
  drawCrosshair(ctx) {
    if (!this.cursor) return;
    const { x, y } = this.cursor;
    ctx.save();
    ctx.lineWidth = 1;
    for (const [color, dash] of [["rgba(0,0,0,0.6)", []], ["rgba(255,255,255,0.85)", [4, 4]]]) {
      ctx.strokeStyle = color;
      ctx.setLineDash(dash);
      ctx.beginPath();
      ctx.moveTo(0, Math.round(y) + 0.5);
      ctx.lineTo(this.cssWidth, Math.round(y) + 0.5);
      ctx.moveTo(Math.round(x) + 0.5, 0);
      ctx.lineTo(Math.round(x) + 0.5, this.cssHeight);
      ctx.stroke();
    }
    ctx.restore();
  }

  // ---------------------------------------------------------------- events

  _local(ev) {
    const r = this.canvas.getBoundingClientRect();
    return { x: ev.clientX - r.left, y: ev.clientY - r.top };
  }

  _bind() {
    const c = this.canvas;
    c.addEventListener("wheel", (ev) => {
      ev.preventDefault();
      const { x, y } = this._local(ev);
      const delta = ev.deltaMode === 1 ? ev.deltaY * 16 : ev.deltaY;
      this.zoomAt(x, y, Math.exp(-delta * 0.0015));
    }, { passive: false });

    c.addEventListener("pointerdown", (ev) => {
      if (ev.button === 2) return; // context menu handles right button
      c.focus({ preventScroll: true });
      const { x, y } = this._local(ev);
      const p = this.toImageNear(x, y);
      const pan = ev.button === 1 || this.spaceDown;
      const handle = pan ? null : this.delegate.hit?.(p.u, p.v, x, y) ?? null;
      this.gesture = { x0: x, y0: y, x, y, moved: false, pan, handle, id: ev.pointerId,
                       button: ev.button };
      c.setPointerCapture(ev.pointerId);
      if (handle) this.delegate.dragStart?.(handle, ev);
      ev.preventDefault();
    });

    c.addEventListener("pointermove", (ev) => {
      const { x, y } = this._local(ev);
      this.cursor = { x, y };
      const g = this.gesture;
      if (g && g.id === ev.pointerId) {
        if (!g.moved && Math.hypot(x - g.x0, y - g.y0) > CLICK_SLOP_PX) g.moved = true;
        if (g.moved) {
          if (g.handle) {
            const p = this.toImageNear(x, y);
            this.delegate.drag?.(g.handle, p.u, p.v, ev);
          } else {
            this.panBy(x - g.x, y - g.y);
            c.classList.add("panning");
          }
        }
        g.x = x; g.y = y;
      }
      const px = this.pixelAt(x, y);
      this.delegate.hover?.(px ? px.u : null, px ? px.v : null, x, y);
      this.invalidate();
    });

    const finish = (ev, cancelled) => {
      const g = this.gesture;
      if (!g || g.id !== ev.pointerId) return;
      this.gesture = null;
      c.classList.remove("panning");
      const { x, y } = this._local(ev);
      const p = this.toImageNear(x, y);
      if (g.handle) {
        this.delegate.dragEnd?.(g.handle, p.u, p.v, ev, { moved: g.moved, cancelled });
      } else if (!g.moved && !g.pan && !cancelled && g.button === 0) {
        this.delegate.click?.(p.u, p.v, ev);
      }
      this.invalidate();
    };
    c.addEventListener("pointerup", (ev) => finish(ev, false));
    c.addEventListener("pointercancel", (ev) => finish(ev, true));

    c.addEventListener("pointerleave", () => {
      if (this.gesture) return;
      this.cursor = null;
      this.delegate.hover?.(null, null);
      this.invalidate();
    });

    c.addEventListener("contextmenu", (ev) => {
      ev.preventDefault();
      const { x, y } = this._local(ev);
      const p = this.toImageNear(x, y);
      this.delegate.contextMenu?.(p.u, p.v, this.delegate.hit?.(p.u, p.v, x, y) ?? null, ev);
    });

    if (this.ownKeys) {
      window.addEventListener("keydown", (ev) => this.keyDown(ev));
      window.addEventListener("keyup", (ev) => this.keyUp(ev));
    }
    window.addEventListener("blur", () => { this.spaceDown = false; c.classList.remove("space-pan"); });
  }

  /** The view's keys (Space held: pan). A page with one keyboard handler passes
   * {keys: false} and calls these from it; true when the key was the view's. */
  keyDown(ev) {
    if (ev.code !== "Space" || isField(ev.target)) return false;
    if (!this.spaceDown) { this.spaceDown = true; this.canvas.classList.add("space-pan"); }
    if (this.cursor || document.activeElement === this.canvas) ev.preventDefault();
    return true;
  }

  keyUp(ev) {
    if (ev.code !== "Space") return false;
    this.spaceDown = false;
    this.canvas.classList.remove("space-pan");
    return true;
  }
}

function isField(t) {
  return t instanceof HTMLElement
    && (t.tagName === "INPUT" || t.tagName === "TEXTAREA" || t.tagName === "SELECT"
        || t.tagName === "BUTTON" || t.isContentEditable);
}
