// The TF editor: the opacity curve with draggable points over the volume's log-scale histogram.
import type { TfPoint } from "../tf/model";

export class TfEditor {
  private drag = -1;
  onChange: (points: TfPoint[]) => void = () => {};
  constructor(
    private canvas: HTMLCanvasElement,
    public points: TfPoint[],
    private histogram: number[] | undefined,
  ) {
    canvas.addEventListener("pointerdown", (e) => this.down(e));
    canvas.addEventListener("pointermove", (e) => this.move(e));
    canvas.addEventListener("pointerup", () => (this.drag = -1));
    canvas.addEventListener("dblclick", (e) => this.add(e));
    canvas.addEventListener("contextmenu", (e) => this.remove(e));
    // Colour stops: a click on the colour strip picks the colour of the nearest point.
    this.picker.type = "color";
    this.picker.style.display = "none";
    canvas.after(this.picker);
    this.picker.addEventListener("input", () => this.recolour());
    this.draw();
  }
  private picker = document.createElement("input");
  private picking = -1;
  private onStrip(e: MouseEvent): boolean {
    const r = this.canvas.getBoundingClientRect();
    return e.clientY - r.top > r.height - 10;
  }
  private recolour() {
    const i = this.picking;
    if (i < 0) return;
    const v = this.picker.value;
    const c = [1, 3, 5].map((k) => parseInt(v.slice(k, k + 2), 16) / 255);
    this.points = this.points.map((p, k) => (k === i ? ([p[0], c[0], c[1], c[2], p[4]] as TfPoint) : p));
    this.draw();
    this.onChange(this.points);
  }
  private xy(e: MouseEvent): [number, number] {
    const r = this.canvas.getBoundingClientRect();
    return [Math.min(1, Math.max(0, (e.clientX - r.left) / r.width)), Math.min(1, Math.max(0, 1 - (e.clientY - r.top) / r.height))];
  }
  private hit(e: MouseEvent): number {
    const [x, y] = this.xy(e);
    let best = -1;
    let bd = 0.03;
    this.points.forEach((p, i) => {
      const d = Math.hypot(p[0] - x, (p[4] - y) * 0.5);
      if (d < bd) {
        bd = d;
        best = i;
      }
    });
    return best;
  }
  private down(e: PointerEvent) {
    if (this.onStrip(e)) {
      const [x] = this.xy(e);
      let best = 0;
      this.points.forEach((p, i) => {
        if (Math.abs(p[0] - x) < Math.abs(this.points[best][0] - x)) best = i;
      });
      this.picking = best;
      const hex = (v: number) => Math.round(v * 255).toString(16).padStart(2, "0");
      const p = this.points[best];
      this.picker.value = `#${hex(p[1])}${hex(p[2])}${hex(p[3])}`;
      this.picker.click();
      return;
    }
    this.drag = this.hit(e);
    if (this.drag >= 0) this.canvas.setPointerCapture(e.pointerId);
  }
  private move(e: PointerEvent) {
    if (this.drag < 0) return;
    const [x, y] = this.xy(e);
    const i = this.drag;
    const lo = i > 0 ? this.points[i - 1][0] : 0;
    const hi = i < this.points.length - 1 ? this.points[i + 1][0] : 1;
    const p = [...this.points[i]] as TfPoint;
    p[0] = Math.min(hi, Math.max(lo, x));
    p[4] = y;
    this.points = this.points.map((q, k) => (k === i ? p : q));
    this.draw();
    this.onChange(this.points);
  }
  private add(e: MouseEvent) {
    const [x, y] = this.xy(e);
    const i = this.points.findIndex((p) => p[0] > x);
    const at = i < 0 ? this.points.length : i;
    const prev = this.points[Math.max(0, at - 1)];
    this.points = [...this.points.slice(0, at), [x, prev[1], prev[2], prev[3], y], ...this.points.slice(at)];
    this.draw();
    this.onChange(this.points);
  }
  private remove(e: MouseEvent) {
    e.preventDefault();
    const i = this.hit(e);
    if (i >= 0 && this.points.length > 1) {
      this.points = this.points.filter((_, k) => k !== i);
      this.draw();
      this.onChange(this.points);
    }
  }
  draw() {
    const c = this.canvas.getContext("2d")!;
    const { width: w, height: h } = this.canvas;
    c.clearRect(0, 0, w, h);
    if (this.histogram?.length) {
      const logs = this.histogram.map((v) => Math.log1p(v));
      const m = Math.max(...logs) || 1;
      c.fillStyle = "#333";
      logs.forEach((v, i) => c.fillRect((i / logs.length) * w, h - (v / m) * h, w / logs.length + 1, (v / m) * h));
    }
    // Colour strip along the bottom.
    for (let x = 0; x < w; x++) {
      const s = x / (w - 1);
      const i = this.points.findIndex((p) => p[0] > s);
      const p = this.points[Math.max(0, i < 0 ? this.points.length - 1 : i - 1)];
      c.fillStyle = `rgb(${p[1] * 255},${p[2] * 255},${p[3] * 255})`;
      c.fillRect(x, h - 10, 1, 10);
    }
    c.strokeStyle = "#fc6";
    c.beginPath();
    this.points.forEach((p, i) => (i ? c.lineTo(p[0] * w, (1 - p[4]) * h) : c.moveTo(p[0] * w, (1 - p[4]) * h)));
    c.stroke();
    c.fillStyle = "#fff";
    for (const p of this.points) c.fillRect(p[0] * w - 3, (1 - p[4]) * h - 3, 6, 6);
  }
}
