// Emission–absorption on the GPU (mirror of render/emission_absorption.rs, pre-integrated path).
import vert from "../shaders/fullscreen.vert?raw";
import frag from "../shaders/emission_absorption.frag?raw";
import { program, type Tex } from "../gl/context";
import { KNOT_TEX_WIDTH, medianSegmentLength, type Splines } from "../api/splines";
import { preintegrate } from "../tf/preint";
import { ArgMaxGrid, keysOf } from "../tf/range_max";

export class EaRenderer {
  private prog: WebGLProgram;
  private knots?: Tex;
  private index?: Tex;
  private pre?: Tex;
  lref = 1;
  m = 256;
  atLevels = false;
  constructor(private gl: WebGL2RenderingContext) {
    this.prog = program(gl, vert, `#version 300 es\n${frag}`);
  }
  private tex(): WebGLTexture {
    const gl = this.gl;
    const t = gl.createTexture()!;
    gl.bindTexture(gl.TEXTURE_2D, t);
    for (const [k, v] of [[gl.TEXTURE_MIN_FILTER, gl.NEAREST], [gl.TEXTURE_MAG_FILTER, gl.NEAREST], [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE]])
      gl.texParameteri(gl.TEXTURE_2D, k, v);
    return t;
  }
  /** Upload a view's splines: `levels` when its scalars are multiples of 1 / (levels − 1). */
  setSplines(s: Splines, diameter: number, opts: { lref?: number; levels?: number } = {}): void {
    const gl = this.gl;
    const k = s.knots.length / 2;
    const rows = Math.max(1, Math.ceil(k / KNOT_TEX_WIDTH));
    const padded = new Float32Array(rows * KNOT_TEX_WIDTH * 2);
    padded.set(s.knots);
    const kt = this.knots?.tex ?? this.tex();
    gl.bindTexture(gl.TEXTURE_2D, kt);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 4);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RG32F, KNOT_TEX_WIDTH, rows, 0, gl.RG, gl.FLOAT, padded);
    this.knots = { tex: kt, width: KNOT_TEX_WIDTH, height: rows, bytes: padded.byteLength };
    const it = this.index?.tex ?? this.tex();
    gl.bindTexture(gl.TEXTURE_2D, it);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RG32UI, s.n, s.n, 0, gl.RG_INTEGER, gl.UNSIGNED_INT, s.index);
    this.index = { tex: it, width: s.n, height: s.n, bytes: s.index.byteLength };
    this.lref = opts.lref ?? medianSegmentLength(s, diameter);
    this.atLevels = opts.levels !== undefined && opts.levels <= 256;
    if (this.atLevels) this.m = opts.levels!;
  }
  /** A TF edit: rebuild the pre-integrated table (the splines stay on the GPU). */
  setTf(table: Float32Array, tie: "smaller" | "larger", density: number, m?: number): void {
    if (m !== undefined && !this.atLevels) this.m = m;
    const grid = new ArgMaxGrid(keysOf(table, false), tie);
    const data = preintegrate(table, grid, density, this.m, this.lref);
    const gl = this.gl;
    const t = this.pre?.tex ?? this.tex();
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, this.m, this.m, 0, gl.RGBA, gl.FLOAT, data);
    this.pre = { tex: t, width: this.m, height: this.m, bytes: data.byteLength };
  }
  gpuBytes(): number {
    return (this.knots?.bytes ?? 0) + (this.index?.bytes ?? 0) + (this.pre?.bytes ?? 0);
  }
  draw(target: { width: number; height: number }): void {
    const gl = this.gl;
    if (!this.knots || !this.index || !this.pre) return;
    const p = this.prog;
    gl.useProgram(p);
    gl.viewport(0, 0, target.width, target.height);
    const bind = (unit: number, name: string, t: Tex) => {
      gl.activeTexture(gl.TEXTURE0 + unit);
      gl.bindTexture(gl.TEXTURE_2D, t.tex);
      gl.uniform1i(gl.getUniformLocation(p, name), unit);
    };
    bind(0, "u_knots", this.knots);
    bind(1, "u_index", this.index);
    bind(2, "u_pre", this.pre);
    gl.uniform1i(gl.getUniformLocation(p, "u_m"), this.m);
    gl.uniform1f(gl.getUniformLocation(p, "u_lref"), this.lref);
    gl.uniform1i(gl.getUniformLocation(p, "u_at_levels"), this.atLevels ? 1 : 0);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }
}
