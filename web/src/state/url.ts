// All view state in the URL hash, so a link reproduces the view.
export interface UrlState {
  dataset?: string;
  mode: string;
  dir: [number, number, number];
  tf: string; // preset name, or "custom"
  points?: number[][]; // custom TF points (s, r, g, b, a)
  density?: number;
  tie: "smaller" | "larger";
  depth: string; // depth-function kind (dsmip modes): ramp or exponential
  dparams?: number[]; // its parameters (ramp: near, far; exponential: density)
  thr: number; // lmip threshold (an intensity)
  thrAuto: boolean; // the threshold is taken from the view's histogram (ui/window.ts)
  intensity: "window" | "tf"; // the grey modes' intensity: a window's grey ramp, or the TF's opacity
  win?: [number, number]; // the window, normalised scalars
  winAuto: boolean; // the window is taken from the view's histogram
  layout: "compact" | "tiled";
  zoom: number; // the image's magnification on the screen
  at: [number, number]; // the image point (uv, row 0 at the top) at the screen's centre
}

export const DEFAULT_STATE: UrlState = { mode: "mip", dir: [0, -1, 0], tf: "ct_bone", tie: "smaller", depth: "ramp", thr: 0.5, thrAuto: true, intensity: "window", winAuto: true, layout: "compact", zoom: 1, at: [0.5, 0.5] };

const r4 = (v: number) => Math.round(v * 1e4) / 1e4;

export function encodeState(s: UrlState): string {
  const p = new URLSearchParams();
  if (s.dataset) p.set("dataset", s.dataset);
  p.set("mode", s.mode);
  p.set("dir", s.dir.map(r4).join(","));
  p.set("tf", s.tf);
  if (s.points) p.set("points", s.points.map((q) => q.map(r4).join(",")).join(";"));
  if (s.density !== undefined) p.set("density", String(r4(s.density)));
  p.set("tie", s.tie);
  p.set("depth", s.depth);
  if (s.dparams) p.set("dparams", s.dparams.map(r4).join(","));
  p.set("thr", String(r4(s.thr)));
  if (s.thrAuto) p.set("tauto", "1");
  p.set("int", s.intensity);
  if (s.win) p.set("win", s.win.map(r4).join(","));
  if (s.winAuto) p.set("wauto", "1");
  p.set("layout", s.layout);
  if (s.zoom !== 1 || s.at[0] !== 0.5 || s.at[1] !== 0.5) {
    p.set("zoom", String(r4(s.zoom)));
    p.set("at", s.at.map(r4).join(","));
  }
  return "#" + p.toString();
}

export function decodeState(hash: string): UrlState {
  const p = new URLSearchParams(hash.replace(/^#/, ""));
  const s: UrlState = { ...DEFAULT_STATE, dir: [...DEFAULT_STATE.dir], at: [...DEFAULT_STATE.at] };
  const ds = p.get("dataset");
  if (ds) s.dataset = ds;
  s.mode = p.get("mode") ?? s.mode;
  const dir = (p.get("dir") ?? "").split(",").map(Number);
  if (dir.length === 3 && dir.every(Number.isFinite)) {
    const n = Math.hypot(dir[0], dir[1], dir[2]);
    if (n > 0) s.dir = [dir[0] / n, dir[1] / n, dir[2] / n];
  }
  s.tf = p.get("tf") ?? s.tf;
  const pts = p.get("points");
  if (pts) {
    const q = pts.split(";").map((t) => t.split(",").map(Number));
    if (q.every((x) => x.length === 5 && x.every(Number.isFinite))) s.points = q;
  }
  const d = Number(p.get("density"));
  if (p.has("density") && Number.isFinite(d)) s.density = d;
  const tie = p.get("tie");
  if (tie === "larger" || tie === "smaller") s.tie = tie;
  const depth = p.get("depth");
  if (depth === "ramp" || depth === "exponential") s.depth = depth;
  const dp = (p.get("dparams") ?? "").split(",").map(Number);
  if (p.has("dparams") && dp.every((v) => Number.isFinite(v) && v >= 0) && dp.length === (s.depth === "ramp" ? 2 : 1)) s.dparams = dp;
  const thr = Number(p.get("thr"));
  if (p.has("thr") && Number.isFinite(thr) && thr >= 0 && thr <= 1) {
    s.thr = thr;
    s.thrAuto = p.get("tauto") === "1";
  }
  const intensity = p.get("int");
  if (intensity === "window" || intensity === "tf") s.intensity = intensity;
  const win = (p.get("win") ?? "").split(",").map(Number);
  if (p.has("win") && win.length === 2 && win.every(Number.isFinite) && 0 <= win[0] && win[0] < win[1] && win[1] <= 1) {
    s.win = [win[0], win[1]];
    s.winAuto = p.get("wauto") === "1";
  }
  const zoom = Number(p.get("zoom"));
  if (p.has("zoom") && Number.isFinite(zoom) && zoom >= 0.5 && zoom <= 32) s.zoom = zoom;
  const at = (p.get("at") ?? "").split(",").map(Number);
  if (at.length === 2 && at.every((v) => Number.isFinite(v) && v >= 0 && v <= 1)) s.at = [at[0], at[1]];
  const layout = p.get("layout");
  if (layout === "compact" || layout === "tiled") s.layout = layout;
  return s;
}
