// Any view from the three orthogonal LS-PRIs on the GPU (mirror of crates/pixelray-core/src/ortho3.rs):
// the axis LS-PRI closest to the view direction is uploaded as a compact knot texture + index
// texture (cols × rows), and shaders/ortho3_main.glsl reconstructs each pixel ray's samples from it
// and feeds them to the mode's own hooks (spline modes) or its range-max projection (MM modes).
import fullVert from "../shaders/fullscreen.vert?raw";
import ortho3Main from "../shaders/ortho3_main.glsl?raw";
import boxClip from "../shaders/box_clip.glsl?raw";
import rangeMax from "../shaders/range_max.glsl?raw";
import mipSrc from "../shaders/mip.frag?raw";
import mopSrc from "../shaders/mop.frag?raw";
import minipSrc from "../shaders/minip.frag?raw";
import { program, upload, type Tex } from "../gl/context";
import { decodeKnots, KNOT_TEX_WIDTH } from "../api/splines";
import type { SplineMode, SplineRenderer } from "./splines";
import type { MmMode, MmRenderer } from "./mm";
import { centre, extent, radius, type Camera, type VolumeBox } from "./lsi";
import type { V3 } from "../ui/sphere";

const mainSrc = `${boxClip}\n${ortho3Main}`;
/** The spline modes of maxima and minima, whose extrema between slices are refined (ortho3.rs
 * `Peaks::All`; the MM modes refine their records, `Peaks::Records`). */
const PEAK_MODES: readonly string[] = ["dsmip_simple", "dsmip", "lmip"];

/** One axis LS-PRI: rays along `axis` through the grid points of the other two axes. */
export interface AxisPri {
  axis: number;
  cols: number;
  rows: number;
  /** Per pixel, row-major (row × cols + col): first knot, count. */
  index: Uint32Array;
  /** (t, s) per knot; t is the world coordinate along the axis. */
  knots: Float32Array;
}

/** ortho3.rs `plane_axes`: the image's (column, row) axes. */
export function planeAxes(axis: number): [number, number] {
  return axis === 0 ? [1, 2] : axis === 1 ? [0, 2] : [0, 1];
}

/** ortho3.rs `Ortho3::axis_for`: the axis closest in angle to `d` (ties to the lower axis). */
export function axisFor(d: V3): number {
  const m = d.map(Math.abs);
  return m[0] >= m[1] && m[0] >= m[2] ? 0 : m[1] >= m[2] ? 1 : 2;
}

/** Stored counts (rows × cols), per-pixel delta-coded voxel indices and scalar codes → AxisPri. */
export function decodeAxis(axis: number, rows: number, cols: number, counts: ArrayLike<number>, tCodes: ArrayLike<number>, sCodes: ArrayLike<number>,
                           tUnit: number, sScale: number): AxisPri {
  const order = Uint32Array.from({ length: rows * cols }, (_, i) => i);
  return { axis, cols, rows, ...decodeKnots(order, counts, tCodes, sCodes, tUnit, sScale) };
}

export type Slicing = "axis" | "view";

export class Ortho3Renderer {
  private tex = new Map<number, { knots: Tex; index: Tex }>();
  private progs = new Map<string, WebGLProgram>();
  constructor(private gl: WebGL2RenderingContext, readonly box: VolumeBox, private axes: AxisPri[]) {}
  /** GPU bytes of the axis textures uploaded so far. */
  gpuBytes(): number {
    let b = 0;
    for (const t of this.tex.values()) b += t.knots.bytes + t.index.bytes;
    return b;
  }
  private axisTex(a: number): { knots: Tex; index: Tex } {
    let t = this.tex.get(a);
    if (!t) {
      const ax = this.axes[a];
      const k = ax.knots.length / 2;
      const rows = Math.max(1, Math.ceil(k / KNOT_TEX_WIDTH));
      const padded = new Float32Array(rows * KNOT_TEX_WIDTH * 2);
      padded.set(ax.knots);
      t = { knots: upload(this.gl, "rg32f", KNOT_TEX_WIDTH, rows, padded), index: upload(this.gl, "rg32ui", ax.cols, ax.rows, ax.index) };
      this.tex.set(a, t);
    }
    return t;
  }
  /** The slice spacing along the ray (the pre-integration length the CPU reference uses). */
  segment(cam: Camera, slicing: Slicing, stepVox: number): number {
    const a = axisFor(cam.direction);
    return slicing === "view" ? stepVox * Math.min(...this.box.spacing) : (stepVox * this.box.spacing[a]) / Math.max(Math.abs(cam.direction[a]), 1e-6);
  }
  private setup(p: WebGLProgram, unit: number, cam: Camera, slicing: Slicing, stepVox: number): number {
    const gl = this.gl;
    const a = axisFor(cam.direction);
    const [ua, va] = planeAxes(a);
    const t = this.axisTex(a);
    gl.activeTexture(gl.TEXTURE0 + unit);
    gl.bindTexture(gl.TEXTURE_2D, t.knots.tex);
    gl.uniform1i(gl.getUniformLocation(p, "u_knots"), unit);
    gl.activeTexture(gl.TEXTURE0 + unit + 1);
    gl.bindTexture(gl.TEXTURE_2D, t.index.tex);
    gl.uniform1i(gl.getUniformLocation(p, "u_index"), unit + 1);
    const u = (n: string) => gl.getUniformLocation(p, n);
    gl.uniform1i(u("u_axis"), a);
    gl.uniform1i(u("u_ua"), ua);
    gl.uniform1i(u("u_va"), va);
    gl.uniform3fv(u("u_ext"), extent(this.box));
    gl.uniform3fv(u("u_sp"), this.box.spacing);
    gl.uniform3fv(u("u_c"), centre(this.box));
    gl.uniform1f(u("u_r"), radius(this.box));
    gl.uniform3fv(u("u_dd"), cam.direction);
    gl.uniform3fv(u("u_dr"), cam.right);
    gl.uniform3fv(u("u_du"), cam.up);
    gl.uniform1i(u("u_slice_axis"), a);
    gl.uniform1f(u("u_h"), slicing === "view" ? stepVox * Math.min(...this.box.spacing) : stepVox * this.box.spacing[a]);
    return unit + 2;
  }
  /** A spline mode through `sr`'s hooks and tables (its TF, depth function and pre-integration
   * length set; see `segment`). `preview`: a reduced frame's, from the nearest ray's spline
   * instead of the four around each sample (not ortho3.rs; refined whole at rest). */
  drawSpline(sr: SplineRenderer, mode: SplineMode, cam: Camera, slicing: Slicing, stepVox: number, target: { width: number; height: number }, preview = false): void {
    const defs = (slicing === "axis" ? "#define SLICE_AXIS\n" : "") + (PEAK_MODES.includes(mode) ? "#define PEAKS\n" : "") + (preview ? "#define NEAREST_RAY\n" : "");
    sr.drawWith(mode, `ortho3_${slicing}${preview ? "_preview" : ""}`, defs, mainSrc, target, (p, unit) => this.setup(p, unit, cam, slicing, stepVox));
  }
  /** An MM mode with `mm`'s range-max tables (`preview` as in drawSpline). */
  drawMm(mm: MmRenderer, mode: MmMode, tie: "smaller" | "larger", cam: Camera, slicing: Slicing, stepVox: number, target: { width: number; height: number }, preview = false): void {
    const gl = this.gl;
    const key = `${mode}:${slicing}${preview ? ":preview" : ""}`;
    let p = this.progs.get(key);
    if (!p) {
      const snippet = { mip: mipSrc, mop: mopSrc, minip: minipSrc }[mode];
      const defs = `#define MM_MODE\n#define PEAKS\n${slicing === "axis" ? "#define SLICE_AXIS\n" : ""}${preview ? "#define NEAREST_RAY\n" : ""}`;
      p = program(gl, fullVert, `#version 300 es\n${defs}${rangeMax}\n${snippet}\n${mainSrc}`);
      this.progs.set(key, p);
    }
    gl.useProgram(p);
    gl.viewport(0, 0, target.width, target.height);
    const unit = this.setup(p, 0, cam, slicing, stepVox);
    mm.bindTables(p, mode, tie, unit);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }
}
