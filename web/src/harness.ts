// Shader test harness: renders a golden case's MM-PRI through the real renderers into a float
// target and reads it back (test/browser_test.mjs compares with the Rust reference).
import { createContext } from "./gl/context";
import { MmRenderer, type MmMode } from "./renderers/mm";
import { tfTable, type TfPoint, type TransferFunction } from "./tf/model";
import { SplineRenderer, SPLINE_MODES, type SplineMode } from "./renderers/splines";
import { splinesFrom } from "./api/splines";
import { depthFrom } from "./tf/depth";
import { clientTableSize } from "./renderers/mm";
import { camera, LsiRenderer, type VolumeBox } from "./renderers/lsi";
import { Ortho3Renderer, planeAxes, type AxisPri, type Slicing } from "./renderers/ortho3";
import type { V3 } from "./ui/sphere";

interface GoldenJob {
  mm: number[];
  n: number;
  tf: { points: TfPoint[]; density_scale: number; table_size: number; tie: "smaller" | "larger" };
  mode: MmMode | SplineMode;
  ls?: { counts: number[]; knots: number[]; tile_px: number; diameter: number; preint_px: number; preint_length: number;
         depth_kind: string; depth_params: number[]; lmip_threshold: number; lmip_prominence?: number; layout?: "compact" | "tiled" };
}

function render(job: GoldenJob): number[] {
  const canvas = document.getElementById("c") as HTMLCanvasElement;
  const gl = createContext(canvas);
  const tf: TransferFunction = { name: "golden", ...job.tf };
  let drawIt: () => void;
  if ((SPLINE_MODES as readonly string[]).includes(job.mode)) {
    const ls = job.ls!;
    const sr = new SplineRenderer(gl, ls.layout ?? "compact");
    sr.setView(splinesFrom(job.n, ls.tile_px, ls.counts, new Float32Array(ls.knots)), new Float32Array(job.mm), ls.diameter, { lref: ls.preint_length });
    sr.depth = depthFrom(ls.depth_kind, ls.depth_params);
    sr.lmipThreshold = ls.lmip_threshold;
    if (ls.lmip_prominence !== undefined) sr.lmipProminence = ls.lmip_prominence;
    sr.setTf(tfTable(tf, clientTableSize(tf)), tf.tie, tf.density_scale, ls.preint_px, tf.points);
    drawIt = () => sr.draw(job.mode as SplineMode, { width: job.n, height: job.n });
  } else {
    const r = new MmRenderer(gl);
    r.setMm(new Float32Array(job.mm), job.n);
    r.setTf(tf);
    drawIt = () => r.draw(job.mode as MmMode, tf.tie, { width: job.n, height: job.n });
  }
  const fb = gl.createFramebuffer();
  const tex = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, tex);
  gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGBA32F, job.n, job.n);
  gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
  gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, tex, 0);
  if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE) throw new Error("float render target unavailable");
  drawIt();
  const px = new Float32Array(job.n * job.n * 4);
  gl.readPixels(0, 0, job.n, job.n, gl.RGBA, gl.FLOAT, px);
  // Rows come bottom-up; the reference is row 0 at the top.
  const out: number[] = new Array(px.length);
  const row = job.n * 4;
  for (let y = 0; y < job.n; y++) for (let i = 0; i < row; i++) out[y * row + i] = px[(job.n - 1 - y) * row + i];
  return out;
}

interface OffsampleJob {
  kind: "lsi_slabs" | "mm_slabs" | "lsi_warp" | "mm_slabs_warp" | "ortho3";
  n: number;
  tf: GoldenJob["tf"];
  mode: MmMode | SplineMode;
  box: VolumeBox;
  source: { mm: number[]; counts: number[]; knots: number[]; tile_px: number; diameter: number; direction: V3; up: V3 };
  target: { direction: V3; up: V3 };
  slabs: number;
  render: { preint_px: number; preint_length: number; depth_kind: string; depth_params: number[]; lmip_threshold: number; lmip_prominence?: number };
  slicing?: Slicing;
  step?: number;
  axes?: { counts: number[]; knots: number[] }[];
}

/** Off-sample outputs through the real renderers (renderers/lsi.ts, renderers/ortho3.ts), read back
 * as float arrays with image row 0 first (slabs: slab-major). */
function renderOffsample(job: OffsampleJob): number[] {
  const canvas = document.getElementById("c") as HTMLCanvasElement;
  const gl = createContext(canvas);
  const tf: TransferFunction = { name: "golden", ...job.tf };
  const n = job.n;
  const table = tfTable(tf, clientTableSize(tf));
  const sr = new SplineRenderer(gl, "compact");
  const src = job.source;
  sr.setView(splinesFrom(n, src.tile_px, src.counts, new Float32Array(src.knots)), new Float32Array(src.mm), src.diameter, { lref: job.render.preint_length });
  sr.depth = depthFrom(job.render.depth_kind, job.render.depth_params);
  sr.lmipThreshold = job.render.lmip_threshold;
  if (job.render.lmip_prominence !== undefined) sr.lmipProminence = job.render.lmip_prominence;
  sr.setTf(table, tf.tie, tf.density_scale, job.render.preint_px, tf.points);
  const mm = new MmRenderer(gl);
  mm.setMm(new Float32Array(src.mm), n);
  mm.setTf(tf);
  const lsi = new LsiRenderer(gl, job.box);
  const scam = camera(src.direction, src.up);
  const dst = camera(job.target.direction, job.target.up);
  if (job.kind === "lsi_slabs" || job.kind === "mm_slabs") {
    const set = job.kind === "lsi_slabs" ? lsi.computeLsi(sr, scam, n, job.slabs) : lsi.computeMmSlabs(sr, scam, n, job.slabs);
    const out: number[] = [];
    for (let j = 0; j < job.slabs; j++) out.push(...lsi.readSlab(set, j, job.kind === "lsi_slabs" ? 4 : 2));
    return out;
  }
  const fb = gl.createFramebuffer()!;
  const tex = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, tex);
  gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGBA32F, n, n);
  gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
  gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, tex, 0);
  const target = { width: n, height: n, fb };
  if (job.kind === "lsi_warp") {
    lsi.warpLsi([{ slabs: lsi.computeLsi(sr, scam, n, job.slabs), weight: 1 }], dst, target);
  } else if (job.kind === "mm_slabs_warp") {
    const mode = job.mode as MmMode;
    lsi.warpMm(mode, [{ slabs: lsi.computeMmSlabs(sr, scam, n, job.slabs), weight: 1 }], dst, target, (p, unit) => mm.bindTables(p, mode, tf.tie, unit));
  } else {
    const axes = job.axes!.map((a, i) => {
      const [ua, va] = planeAxes(i);
      return decodedAxis(i, job.box.dims[va], job.box.dims[ua], a.counts, a.knots);
    });
    const o3 = new Ortho3Renderer(gl, job.box, axes);
    gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
    if ((SPLINE_MODES as readonly string[]).includes(job.mode)) {
      const o3sr = new SplineRenderer(gl, "compact");
      o3sr.setLref(job.render.preint_length);
      o3sr.diameter = src.diameter;
      o3sr.depth = sr.depth;
      o3sr.lmipThreshold = sr.lmipThreshold;
      o3sr.lmipProminence = sr.lmipProminence;
      o3sr.setTf(table, tf.tie, tf.density_scale, job.render.preint_px, tf.points);
      gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
      o3.drawSpline(o3sr, job.mode as SplineMode, dst, job.slicing!, job.step!, target);
    } else {
      o3.drawMm(mm, job.mode as MmMode, tf.tie, dst, job.slicing!, job.step!, target);
    }
  }
  gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
  const px = new Float32Array(n * n * 4);
  gl.readPixels(0, 0, n, n, gl.RGBA, gl.FLOAT, px);
  const out: number[] = new Array(px.length);
  const row = n * 4;
  for (let y = 0; y < n; y++) for (let i = 0; i < row; i++) out[y * row + i] = px[(n - 1 - y) * row + i];
  return out;
}

/** Axis LS-PRI from already-decoded counts (rows × cols) and row-major knots. */
function decodedAxis(axis: number, rows: number, cols: number, counts: number[], knots: number[]): AxisPri {
  const index = new Uint32Array(rows * cols * 2);
  let k = 0;
  for (let p = 0; p < rows * cols; p++) {
    index[2 * p] = k;
    index[2 * p + 1] = counts[p];
    k += counts[p];
  }
  return { axis, rows, cols, index, knots: new Float32Array(knots) };
}

(window as unknown as { renderGolden: typeof render }).renderGolden = render;
(window as unknown as { renderOffsample: typeof renderOffsample }).renderOffsample = renderOffsample;
document.title = "harness ready";
