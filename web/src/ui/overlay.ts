// What the view's overlay shows over the image: orientation axes, a scale bar in world units
// and a colour legend. Pure geometry here (tested in overlay.spec.ts); `drawOverlay` paints it.
import type { V3 } from "./sphere";
import { uiContext2d } from "./canvas2d";

const dot = (a: V3, b: V3) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

/** An axis of the volume as the screen shows it: its end's offset (x right, y down, at most 1)
 * and whether it points away from the viewer (into the screen). */
export interface ScreenAxis {
  label: string;
  dx: number;
  dy: number;
  away: boolean;
}

/** The volume's +x, +y, +z axes on the screen of an orthographic camera looking along `d` with
 * the image's right `right` and up `up` (geom/camera.rs: column along right, row down along −up). */
export function screenAxes(d: V3, right: V3, up: V3, labels = ["x", "y", "z"]): ScreenAxis[] {
  const unit: V3[] = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
  return unit.map((a, i) => ({ label: labels[i], dx: dot(a, right), dy: -dot(a, up), away: dot(a, d) > 1e-9 }));
}

/** The patient directions an LPS vector points to, largest first ("L", "PS" for an oblique
 * one): a letter per component of at least `least` of its length (offsample.patient_letters). */
export function patientLetters(p: V3, least = 0.25): string {
  const n = Math.hypot(p[0], p[1], p[2]) || 1;
  return [0, 1, 2]
    .sort((a, b) => Math.abs(p[b]) - Math.abs(p[a]) || a - b)
    .filter((i) => Math.abs(p[i]) >= least * n)
    .map((i) => (p[i] > 0 ? "LPS" : "RAI")[i])
    .join("");
}

export interface EdgeLabels { left: string; right: string; top: string; bottom: string }

/** The patient directions the image's edges face, as radiology viewers label them: the screen's
 * right is the camera's `right`, its top `up` (world vectors along the voxel axes); `axes` are
 * the voxel axes x, y, z as LPS vectors (the store's `volume.orientation`). */
export function edgeLabels(right: V3, up: V3, axes: V3[]): EdgeLabels {
  const patient = (w: V3, s: number): V3 =>
    [0, 1, 2].map((k) => s * (w[0] * axes[0][k] + w[1] * axes[1][k] + w[2] * axes[2][k])) as V3;
  return { right: patientLetters(patient(right, 1)), left: patientLetters(patient(right, -1)),
           top: patientLetters(patient(up, 1)), bottom: patientLetters(patient(up, -1)) };
}

/** A scale bar for `worldPerPx` world units per screen pixel: a round length (1, 2 or 5 × 10^k)
 * whose bar is at most `maxPx` long, and that bar's length in pixels. */
export function scaleBar(worldPerPx: number, maxPx: number): { length: number; px: number } {
  const most = worldPerPx * maxPx;
  if (!(most > 0) || !Number.isFinite(most)) return { length: 0, px: 0 };
  const mag = 10 ** Math.floor(Math.log10(most));
  const length = [5, 2, 1].map((m) => m * mag).find((l) => l <= most) ?? mag;
  return { length, px: length / worldPerPx };
}

/** A length with at most 3 significant digits and its unit. */
export function formatLength(v: number, unit: string): string {
  const s = Math.abs(v) >= 1e4 || (Math.abs(v) < 1e-2 && v !== 0) ? v.toExponential(0) : String(Number(v.toPrecision(3)));
  return unit ? `${s} ${unit}` : s;
}

/** The spacing's unit, where the source format says it: millimetres for the medical formats
 * and for any volume placed in patient space (`oriented`: a DICOM series is a folder). */
export function spacingUnit(source: string, oriented = false): string {
  return oriented || /\.(nii(\.gz)?|nrrd|nhdr|dcm|mha|mhd)$/i.test(source) ? "mm" : "";
}

export interface Legend {
  /** RGB in [0, 1] at the strip's columns, left (low) to right (high). */
  colours: [number, number, number][];
  lo: string;
  hi: string;
  title: string;
}

export interface OverlayState {
  axes: ScreenAxis[];
  /** World units per CSS pixel of the image as shown. */
  worldPerPx: number;
  unit: string;
  legend: Legend | null;
  /** Patient directions at the image's edges, where the volume records its orientation. */
  edges: EdgeLabels | null;
}

/** Paint the overlay on `c` (its backing store in device pixels, `dpr` per CSS pixel). */
export function drawOverlay(c: HTMLCanvasElement, dpr: number, s: OverlayState, light: boolean) {
  const g = uiContext2d(c);
  g.setTransform(1, 0, 0, 1, 0, 0);
  g.clearRect(0, 0, c.width, c.height);
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  const w = c.width / dpr;
  const h = c.height / dpr;
  const ink = light ? "#222" : "#eee";
  const halo = light ? "rgba(255,255,255,0.7)" : "rgba(0,0,0,0.7)";
  g.font = "12px system-ui, sans-serif";
  g.lineCap = "round";
  const text = (t: string, x: number, y: number, align: CanvasTextAlign = "left") => {
    g.textAlign = align;
    g.lineWidth = 3;
    g.strokeStyle = halo;
    g.strokeText(t, x, y);
    g.fillStyle = ink;
    g.fillText(t, x, y);
  };
  // Orientation axes, bottom left: the axes pointing away from you dashed.
  const ox = 36;
  const oy = h - 36;
  const colours: Record<string, string> = { x: "#e55", y: "#5c5", z: "#59f" };
  for (const a of [...s.axes].sort((p, q) => Number(q.away) - Number(p.away))) {
    g.setLineDash(a.away ? [3, 3] : []);
    g.strokeStyle = colours[a.label] ?? ink;
    g.lineWidth = 2.5;
    g.beginPath();
    g.moveTo(ox, oy);
    g.lineTo(ox + 24 * a.dx, oy + 24 * a.dy);
    g.stroke();
    g.setLineDash([]);
    if (Math.hypot(a.dx, a.dy) > 0.2) text(a.label, ox + 31 * a.dx, oy + 31 * a.dy + 4, "center");
  }
  // Patient directions at the middle of each edge (L/R, A/P, S/I).
  if (s.edges) {
    g.font = "bold 14px system-ui, sans-serif";
    text(s.edges.left, 8, h / 2 + 5, "left");
    text(s.edges.right, w - 8, h / 2 + 5, "right");
    text(s.edges.top, w / 2, 18, "center");
    text(s.edges.bottom, w / 2, h - 8, "center");
    g.font = "12px system-ui, sans-serif";
  }
  // Scale bar, bottom right.
  const bar = scaleBar(s.worldPerPx, Math.min(160, w * 0.3));
  if (bar.px > 0) {
    const x1 = w - 14;
    const x0 = x1 - bar.px;
    const y = h - 16;
    g.lineWidth = 5;
    g.strokeStyle = halo;
    g.beginPath();
    g.moveTo(x0, y);
    g.lineTo(x1, y);
    g.stroke();
    g.lineWidth = 2;
    g.strokeStyle = ink;
    g.beginPath();
    g.moveTo(x0, y - 4);
    g.lineTo(x0, y);
    g.lineTo(x1, y);
    g.lineTo(x1, y - 4);
    g.stroke();
    text(formatLength(bar.length, s.unit), (x0 + x1) / 2, y - 6, "center");
  }
  // Colour legend, top right.
  if (s.legend) {
    const lw = Math.min(140, w * 0.3);
    const x0 = w - 14 - lw;
    const y0 = 22;
    const n = s.legend.colours.length;
    g.fillStyle = halo;
    g.fillRect(x0 - 1, y0 - 1, lw + 2, 12);
    s.legend.colours.forEach((rgb, i) => {
      g.fillStyle = `rgb(${rgb.map((v) => Math.round(v * 255)).join(",")})`;
      g.fillRect(x0 + (i * lw) / n, y0, lw / n + 0.5, 10);
    });
    text(s.legend.title, x0 + lw, y0 - 5, "right");
    text(s.legend.lo, x0, y0 + 24, "left");
    text(s.legend.hi, x0 + lw, y0 + 24, "right");
  }
}
