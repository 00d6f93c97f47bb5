// Window/level for the grey modes: their intensity is a grey ramp over a scalar window
// [lo, hi] (0 below, 1 above, linear between) instead of the TF's opacity; the window starts
// from the shown view's own values, as an image viewer's auto contrast does. `pixelray render
// --window` draws the same ramp on the CPU (python/pixelray/tf.py `window_tf`).
import type { Splines } from "../api/splines";
import type { TfPoint, TransferFunction } from "../tf/model";

/** The modes whose image is a grey intensity (docs/render-modes.md). */
export const GREY_MODES = ["mip", "minip", "dsmip_simple", "dsmip", "lmip", "average"] as const;
export const isGrey = (m: string) => (GREY_MODES as readonly string[]).includes(m);

/** Names and one-line descriptions of the modes, as the mode menu shows them. */
export const MODE_INFO: Record<string, { label: string; about: string }> = {
  mip: { label: "Maximum intensity (MIP)", about: "the brightest value along each ray" },
  mop: { label: "Maximum opacity (MOP)", about: "the TF colour where each ray is most opaque" },
  minip: { label: "Minimum intensity (MinIP)", about: "the darkest value along each ray (shows structure only where rays stay inside the object)" },
  dsmip_simple: { label: "Depth-shaded MIP (fast)", about: "the MIP, darker the farther back its maximum lies" },
  dsmip: { label: "Depth-shaded MIP", about: "the largest depth-weighted intensity along each ray" },
  lmip: { label: "Local MIP", about: "the first local maximum above the threshold along each ray" },
  emission: { label: "Emission", about: "the glow of the TF colours summed along each ray" },
  absorption: { label: "Absorption (X-ray)", about: "a dark absorber over white light, like a radiograph" },
  emission_absorption: { label: "Volume rendering (emission + absorption)", about: "the TF colours composited front to back" },
  average: { label: "Average intensity", about: "the mean value along each ray" },
};

/** A window in normalised scalars (the store's value range is [0, 1]). */
export interface Window {
  lo: number;
  hi: number;
}

/** The grey ramp TF of a window (the smallest width 1/4096, so that it is a ramp). */
export function windowTf(w: Window): TransferFunction {
  const lo = Math.min(1 - 1 / 4096, Math.max(0, w.lo));
  const hi = Math.min(1, Math.max(lo + 1 / 4096, w.hi));
  const pts: TfPoint[] = [];
  if (lo > 0) pts.push([0, 0, 0, 0, 0]);
  pts.push([lo, 0, 0, 0, 0], [hi, 1, 1, 1, 1]);
  if (hi < 1) pts.push([1, 1, 1, 1, 1]);
  return { name: "window", points: pts, density_scale: 1, table_size: 4096, tie: "smaller" };
}

/** The intensity of scalar `s` under the window. */
export const windowed = (w: Window, s: number) => Math.min(1, Math.max(0, (s - w.lo) / Math.max(1 / 4096, w.hi - w.lo)));

const BINS = 4096;

/** The `ps` percentiles (0..100) of `values` in [0, 1] (a 4096-bin histogram: within 1/4096). */
export function percentiles(values: ArrayLike<number>, ps: number[]): number[] {
  const h = new Uint32Array(BINS);
  let n = 0;
  for (let i = 0; i < values.length; i++) {
    const v = values[i];
    if (!(v >= 0 && v <= 1)) continue;
    h[Math.min(BINS - 1, Math.floor(v * BINS))]++;
    n++;
  }
  if (n === 0) return ps.map(() => 0);
  return ps.map((p) => {
    const want = (p / 100) * n;
    let acc = 0;
    for (let b = 0; b < BINS; b++) {
      acc += h[b];
      if (acc >= want && acc > 0) return (b + 0.5) / BINS;
    }
    return 1;
  });
}

/** The per-pixel values a grey mode's window is taken from, over the pixels whose rays meet the
 * volume: each ray's minimum for minip, its mean scalar for average (from the splines when they
 * are here), else its maximum. */
export function viewValues(mode: string, mm: Float32Array, splines?: Splines): Float32Array {
  const n = mm.length / 2;
  const out = new Float32Array(n);
  let k = 0;
  const mean = mode === "average" && splines !== undefined;
  for (let p = 0; p < n; p++) {
    const lo = mm[2 * p];
    const hi = mm[2 * p + 1];
    if (!(lo <= hi)) continue; // an empty pixel
    if (mean) {
      const first = splines!.index[2 * p];
      const count = splines!.index[2 * p + 1];
      const kn = splines!.knots;
      if (count < 2) {
        out[k++] = count ? kn[2 * first + 1] : lo;
        continue;
      }
      let area = 0;
      for (let i = first + 1; i < first + count; i++) area += 0.5 * (kn[2 * i - 1] + kn[2 * i + 1]) * (kn[2 * i] - kn[2 * i - 2]);
      const len = kn[2 * (first + count - 1)] - kn[2 * first];
      out[k++] = len > 0 ? area / len : kn[2 * first + 1];
    } else out[k++] = mode === "minip" ? lo : hi;
  }
  return out.subarray(0, k);
}

/** The auto window of a grey mode on a view: its values' 1st to 99.5th percentile. `flat`: they
 * span less than 1/256 (every ray gives about the same value; the image is one grey). */
export function autoWindow(mode: string, mm: Float32Array, splines?: Splines): Window & { flat: boolean } {
  const [lo, hi] = percentiles(viewValues(mode, mm, splines), [1, 99.5]);
  const flat = hi - lo < 1 / 256;
  return flat ? { lo: Math.max(0, lo - 1 / 512), hi: Math.max(0, lo - 1 / 512) + 1 / 64, flat } : { lo, hi, flat };
}

/** lmip's threshold (an intensity under `w`) from the view's ray maxima: the 25th percentile of
 * those above 5 % of the window, so that on a quarter of the lit rays the search never starts (the
 * image is the MIP there) and on the others it stops at the first maximum above tissue level. */
export function autoThreshold(mm: Float32Array, w: Window): number {
  const max = viewValues("mip", mm);
  const lit = new Float32Array(max.length);
  let k = 0;
  for (const v of max) {
    const i = windowed(w, v);
    if (i > 0.05) lit[k++] = i;
  }
  if (k === 0) return 0.5;
  const [p] = percentiles(lit.subarray(0, k), [25]);
  return Math.round(p * 100) / 100;
}
