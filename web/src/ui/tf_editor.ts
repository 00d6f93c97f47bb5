// The TF editor: the opacity curve with its points over the volume's log-scale histogram, the
// colour strip below it (both drawn from the same interpolated TF, `evalTf`), a value axis in
// data units, the selected point's fields, undo/redo and keyboard editing.
import { evalTf, type TfPoint } from "../tf/model";
import { uiContext2d } from "./canvas2d";

/** The fields that edit the selected point. */
export interface PointFields {
  value: HTMLInputElement;
  alpha: HTMLInputElement;
  colour: HTMLInputElement;
  remove: HTMLButtonElement;
}

/** Layout in canvas pixels: the curve's plot, the colour strip, the axis under it. */
const PAD = 6;
const STRIP = 14;
const AXIS = 16;
/** A point is hit within this many CSS pixels. */
export const HIT_PX = 9;
const UNDO_MAX = 100;

const hex = (v: number) => Math.round(Math.min(1, Math.max(0, v)) * 255).toString(16).padStart(2, "0");
const same = (a: TfPoint[], b: TfPoint[]) => a.length === b.length && a.every((p, i) => p.every((v, k) => v === b[i][k]));

/** Tick values for an axis over [lo, hi]: about `n` round numbers. */
export function ticks(lo: number, hi: number, n = 5): number[] {
  const span = hi - lo;
  if (!(span > 0) || !Number.isFinite(span)) return [lo];
  const raw = span / n;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) ?? 10 * mag;
  const out: number[] = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return out;
}

export class TfEditor {
  /** The point dragged (−1: none), and the points when the drag began (for undo). */
  private drag = -1;
  private dragFrom: TfPoint[] | null = null;
  /** The selected point (its fields below the canvas), −1: none. */
  selected = -1;
  private past: TfPoint[][] = [];
  private future: TfPoint[][] = [];
  onChange: (points: TfPoint[]) => void = () => {};
  /** Whether a point is being dragged (its changes come as the pointer moves). */
  get dragging(): boolean {
    return this.drag >= 0;
  }
  constructor(
    private canvas: HTMLCanvasElement,
    public points: TfPoint[],
    private histogram: number[] | undefined,
    /** The data values of normalised scalars 0 and 1 (the store's value range). */
    private valueRange: [number, number],
    private fields?: PointFields,
    /** Drawn first once this settles (the page's first image: the view comes before the panel). */
    firstDraw?: Promise<unknown>,
  ) {
    canvas.addEventListener("pointerdown", (e) => this.down(e));
    canvas.addEventListener("pointermove", (e) => this.move(e));
    canvas.addEventListener("pointerup", () => this.up());
    canvas.addEventListener("pointercancel", () => this.up());
    canvas.addEventListener("dblclick", (e) => this.add(e));
    canvas.addEventListener("contextmenu", (e) => this.remove(e));
    canvas.addEventListener("keydown", (e) => this.key(e));
    if (fields) {
      fields.value.addEventListener("change", () => this.fromFields("value"));
      fields.alpha.addEventListener("change", () => this.fromFields("alpha"));
      fields.colour.addEventListener("input", () => this.fromFields("colour"));
      fields.remove.addEventListener("click", () => this.removeAt(this.selected));
    }
    if (firstDraw) void firstDraw.then(() => this.draw());
    else this.draw();
  }

  // Geometry: canvas pixels of a point, and the CSS-to-canvas scale.
  private get plot() {
    const { width: w, height: h } = this.canvas;
    return { x0: PAD, x1: w - PAD, y0: PAD, y1: h - STRIP - AXIS - 4 };
  }
  private px(p: TfPoint): [number, number] {
    const g = this.plot;
    return [g.x0 + p[0] * (g.x1 - g.x0), g.y1 - p[4] * (g.y1 - g.y0)];
  }
  /** The event's place in canvas pixels, and canvas pixels per CSS pixel. */
  private at(e: MouseEvent): { x: number; y: number; scale: number } {
    const r = this.canvas.getBoundingClientRect();
    const scale = this.canvas.width / Math.max(1, r.width);
    return { x: (e.clientX - r.left) * scale, y: (e.clientY - r.top) * ((this.canvas.height / Math.max(1, r.height)) || scale), scale };
  }
  /** The normalised scalar and opacity of a place (clamped to the plot). */
  private sa(x: number, y: number): [number, number] {
    const g = this.plot;
    return [Math.min(1, Math.max(0, (x - g.x0) / (g.x1 - g.x0))), Math.min(1, Math.max(0, (g.y1 - y) / (g.y1 - g.y0)))];
  }
  private onStrip(y: number): boolean {
    const h = this.canvas.height;
    return y >= h - STRIP - AXIS - 2 && y <= h - AXIS + 2;
  }
  /** The point within HIT_PX CSS pixels of the event (the nearest), −1: none. */
  hitAt(e: MouseEvent): number {
    const { x, y, scale } = this.at(e);
    let best = -1;
    let bd = HIT_PX * scale;
    this.points.forEach((p, i) => {
      const [px, py] = this.px(p);
      const d = Math.hypot(px - x, py - y);
      if (d <= bd) {
        bd = d;
        best = i;
      }
    });
    return best;
  }
  /** Page coordinates (CSS pixels) of point `i`, for tests. */
  clientOf(i: number): [number, number] {
    const r = this.canvas.getBoundingClientRect();
    const [x, y] = this.px(this.points[i]);
    return [r.left + (x * r.width) / this.canvas.width, r.top + (y * r.height) / this.canvas.height];
  }

  // Changes: every one goes through `set`, which keeps undo.
  /** New points (`record`: undoable, as one step). */
  set(points: TfPoint[], record = true) {
    if (same(points, this.points)) return;
    if (record) this.remember(this.points);
    this.points = points;
    if (this.selected >= points.length) this.selected = points.length - 1;
    this.draw();
    this.onChange(this.points);
  }
  private remember(pts: TfPoint[]) {
    this.past.push(pts);
    if (this.past.length > UNDO_MAX) this.past.shift();
    this.future = [];
  }
  undo() {
    const p = this.past.pop();
    if (!p) return;
    this.future.push(this.points);
    this.points = p;
    this.selected = Math.min(this.selected, p.length - 1);
    this.draw();
    this.onChange(this.points);
  }
  redo() {
    const p = this.future.pop();
    if (!p) return;
    this.past.push(this.points);
    this.points = p;
    this.selected = Math.min(this.selected, p.length - 1);
    this.draw();
    this.onChange(this.points);
  }
  get canUndo() {
    return this.past.length > 0;
  }
  get canRedo() {
    return this.future.length > 0;
  }
  /** Point `i` moved to scalar `s` (kept between its neighbours) and opacity `a`. */
  private moved(pts: TfPoint[], i: number, s: number, a: number): TfPoint[] {
    const lo = i > 0 ? pts[i - 1][0] : 0;
    const hi = i < pts.length - 1 ? pts[i + 1][0] : 1;
    const p = [...pts[i]] as TfPoint;
    p[0] = Math.min(hi, Math.max(lo, s));
    p[4] = Math.min(1, Math.max(0, a));
    return pts.map((q, k) => (k === i ? p : q));
  }
  select(i: number) {
    this.selected = i;
    this.draw();
  }

  // Pointer.
  private down(e: PointerEvent) {
    if (e.button !== 0) return;
    const { x, y } = this.at(e);
    const hit = this.hitAt(e);
    if (hit < 0 && this.onStrip(y)) {
      // A click on the colour strip: the nearest point, its colour field.
      const [s] = this.sa(x, y);
      let best = 0;
      this.points.forEach((p, i) => {
        if (Math.abs(p[0] - s) < Math.abs(this.points[best][0] - s)) best = i;
      });
      this.select(best);
      this.fields?.colour.click();
      return;
    }
    if (hit >= 0) {
      this.select(hit);
      this.drag = hit;
      this.dragFrom = this.points;
      this.canvas.setPointerCapture(e.pointerId);
    }
  }
  private move(e: PointerEvent) {
    if (this.drag < 0) return;
    const { x, y } = this.at(e);
    const [s, a] = this.sa(x, y);
    this.points = this.moved(this.points, this.drag, s, a);
    this.draw();
    this.onChange(this.points);
  }
  private up() {
    if (this.drag >= 0 && this.dragFrom && !same(this.dragFrom, this.points)) this.remember(this.dragFrom);
    this.drag = -1;
    this.dragFrom = null;
  }
  private add(e: MouseEvent) {
    const { x, y } = this.at(e);
    if (this.hitAt(e) >= 0 || this.onStrip(y)) return;
    const [s, a] = this.sa(x, y);
    const i = this.points.findIndex((p) => p[0] > s);
    const at = i < 0 ? this.points.length : i;
    const c = evalTf(this.points, s);
    this.set([...this.points.slice(0, at), [s, c[0], c[1], c[2], a], ...this.points.slice(at)]);
    this.select(at);
  }
  private remove(e: MouseEvent) {
    e.preventDefault();
    this.removeAt(this.hitAt(e));
  }
  private removeAt(i: number) {
    if (i < 0 || i >= this.points.length || this.points.length <= 1) return;
    this.set(this.points.filter((_, k) => k !== i));
    this.select(Math.min(i, this.points.length - 1));
  }

  // Keyboard: Tab selects the next point (Shift+Tab the previous; past the ends focus moves on),
  // arrows move it (value by 1/255 of the range, opacity by 0.01; Shift: 10×), Delete removes it.
  private key(e: KeyboardEvent) {
    const n = this.points.length;
    if (e.key === "Tab") {
      const next = this.selected + (e.shiftKey ? -1 : 1);
      if (next < 0 || next >= n) {
        this.select(-1);
        return; // focus leaves the editor
      }
      e.preventDefault();
      this.select(next);
      return;
    }
    if ((e.ctrlKey || e.metaKey) && e.key.toLowerCase() === "z") {
      e.preventDefault();
      e.stopPropagation();
      if (e.shiftKey) this.redo();
      else this.undo();
      return;
    }
    const i = this.selected;
    if (i < 0) return;
    const k = e.shiftKey ? 10 : 1;
    const d: Record<string, [number, number]> = { ArrowLeft: [-k / 255, 0], ArrowRight: [k / 255, 0], ArrowUp: [0, k * 0.01], ArrowDown: [0, -k * 0.01] };
    if (e.key in d) {
      e.preventDefault();
      e.stopPropagation();
      const [ds, da] = d[e.key];
      this.set(this.moved(this.points, i, this.points[i][0] + ds, this.points[i][4] + da));
    } else if (e.key === "Delete" || e.key === "Backspace") {
      e.preventDefault();
      this.removeAt(i);
    }
  }

  // The selected point's fields.
  private toData(s: number) {
    const [lo, hi] = this.valueRange;
    return lo + s * (hi - lo);
  }
  private fromData(v: number) {
    const [lo, hi] = this.valueRange;
    return hi > lo ? (v - lo) / (hi - lo) : 0;
  }
  private fromFields(which: "value" | "alpha" | "colour") {
    const f = this.fields!;
    const i = this.selected;
    if (i < 0) return;
    const p = this.points[i];
    if (which === "colour") {
      const c = [1, 3, 5].map((k) => parseInt(f.colour.value.slice(k, k + 2), 16) / 255);
      this.set(this.points.map((q, k) => (k === i ? ([q[0], c[0], c[1], c[2], q[4]] as TfPoint) : q)));
      return;
    }
    const el = which === "value" ? f.value : f.alpha;
    const v = Number(el.value);
    const lo = i > 0 ? this.points[i - 1][0] : 0;
    const hi = i < this.points.length - 1 ? this.points[i + 1][0] : 1;
    const s = which === "value" ? this.fromData(v) : p[0];
    const ok = el.value.trim() !== "" && Number.isFinite(v) && (which === "value" ? s >= lo - 1e-9 && s <= hi + 1e-9 : v >= 0 && v <= 1);
    el.setAttribute("aria-invalid", String(!ok));
    el.title = ok ? "" : which === "value" ? `a value from ${this.toData(lo).toPrecision(4)} to ${this.toData(hi).toPrecision(4)} (between the neighbouring points)` : "an opacity from 0 to 1";
    if (!ok) return;
    this.set(this.moved(this.points, i, s, which === "alpha" ? v : p[4]));
  }
  private showFields() {
    const f = this.fields;
    if (!f) return;
    const p = this.points[this.selected];
    for (const el of [f.value, f.alpha, f.colour, f.remove]) el.disabled = !p;
    if (!p) return;
    if (document.activeElement !== f.value) {
      f.value.value = String(Number(this.toData(p[0]).toPrecision(6)));
      f.value.removeAttribute("aria-invalid");
    }
    if (document.activeElement !== f.alpha) {
      f.alpha.value = String(Math.round(p[4] * 1000) / 1000);
      f.alpha.removeAttribute("aria-invalid");
    }
    f.colour.value = `#${hex(p[1])}${hex(p[2])}${hex(p[3])}`;
  }

  /** The canvas pixel in the middle of the strip's column nearest the fraction `f` of the axis,
   * and that column's scalar (as `draw` paints it). */
  stripAt(f: number): { x: number; y: number; s: number } {
    const g = this.plot;
    const x = Math.round(g.x0 + f * (g.x1 - g.x0));
    return { x, y: this.canvas.height - AXIS - STRIP / 2, s: Math.min(1, Math.max(0, (x - g.x0) / (g.x1 - g.x0))) };
  }
  /** The TF's RGB at scalar `s`: what the strip shows there. */
  stripColour(s: number): [number, number, number] {
    const c = evalTf(this.points, s);
    return [c[0], c[1], c[2]];
  }

  draw() {
    const c = uiContext2d(this.canvas);
    const { width: w, height: h } = this.canvas;
    const g = this.plot;
    c.clearRect(0, 0, w, h);
    c.fillStyle = "#000";
    c.fillRect(g.x0, g.y0, g.x1 - g.x0, g.y1 - g.y0);
    if (this.histogram?.length) {
      const logs = this.histogram.map((v) => Math.log1p(v));
      const m = Math.max(...logs) || 1;
      const bw = (g.x1 - g.x0) / logs.length;
      c.fillStyle = "#333";
      logs.forEach((v, i) => c.fillRect(g.x0 + i * bw, g.y1 - (v / m) * (g.y1 - g.y0), bw + 0.5, (v / m) * (g.y1 - g.y0)));
    }
    // The colour strip and the curve, both from the interpolated TF at every column.
    const sy = h - STRIP - AXIS;
    c.strokeStyle = "#fc6";
    c.lineWidth = 1.5;
    c.beginPath();
    for (let x = Math.floor(g.x0); x <= Math.ceil(g.x1); x++) {
      const s = Math.min(1, Math.max(0, (x - g.x0) / (g.x1 - g.x0)));
      const v = evalTf(this.points, s);
      c.fillStyle = `rgb(${Math.round(v[0] * 255)},${Math.round(v[1] * 255)},${Math.round(v[2] * 255)})`;
      c.fillRect(x, sy, 1, STRIP);
      const y = g.y1 - v[3] * (g.y1 - g.y0);
      if (x === Math.floor(g.x0)) c.moveTo(x, y);
      else c.lineTo(x, y);
    }
    c.stroke();
    // Points: a ring for each, filled for the selected one.
    this.points.forEach((p, i) => {
      const [x, y] = this.px(p);
      c.beginPath();
      c.arc(x, y, i === this.selected ? 6 : 4.5, 0, 2 * Math.PI);
      c.fillStyle = `rgb(${Math.round(p[1] * 255)},${Math.round(p[2] * 255)},${Math.round(p[3] * 255)})`;
      c.fill();
      c.lineWidth = i === this.selected ? 2.5 : 1.5;
      c.strokeStyle = i === this.selected ? "#fc6" : "#fff";
      c.stroke();
    });
    // The value axis, in data units.
    c.fillStyle = "#aaa";
    c.strokeStyle = "#777";
    c.lineWidth = 1;
    c.font = "10px system-ui, sans-serif";
    c.textBaseline = "top";
    const [lo, hi] = this.valueRange;
    for (const v of ticks(lo, hi)) {
      const x = g.x0 + this.fromData(v) * (g.x1 - g.x0);
      c.beginPath();
      c.moveTo(x, h - AXIS);
      c.lineTo(x, h - AXIS + 3);
      c.stroke();
      const label = Math.abs(v) >= 1e5 || (Math.abs(v) < 1e-2 && v !== 0) ? v.toExponential(1) : String(Number(v.toPrecision(4)));
      const tw = c.measureText(label).width;
      c.fillText(label, Math.min(w - tw, Math.max(0, x - tw / 2)), h - AXIS + 4);
    }
    this.showFields();
  }
}
