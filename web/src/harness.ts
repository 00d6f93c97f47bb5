// Shader test harness: renders a golden case's MM-PRI through the real renderers into a float
// target and reads it back (test/browser_test.mjs compares with the Rust reference).
import { createContext } from "./gl/context";
import { MmRenderer, type MmMode } from "./renderers/mm";
import { tfTable, type TfPoint, type TransferFunction } from "./tf/model";
import { SplineRenderer, SPLINE_MODES, type SplineMode } from "./renderers/splines";
import { splinesFrom } from "./api/splines";
import { depthFrom } from "./tf/depth";
import { clientTableSize } from "./renderers/mm";

interface GoldenJob {
  mm: number[];
  n: number;
  tf: { points: TfPoint[]; density_scale: number; table_size: number; tie: "smaller" | "larger" };
  mode: MmMode | SplineMode;
  ls?: { counts: number[]; knots: number[]; tile_px: number; diameter: number; preint_px: number; preint_length: number;
         depth_kind: string; depth_params: number[]; lmip_threshold: number; layout?: "compact" | "tiled" };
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

(window as unknown as { renderGolden: typeof render }).renderGolden = render;
document.title = "harness ready";
