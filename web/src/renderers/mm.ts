// MM-PRI modes on the GPU (mip, mop, minip): the mirror of crates/pixelray-core/src/render/{mip,mop,minip}.rs.
// A TF edit rebuilds the TF table texture and the arg-max grid (incrementally for a sub-range edit);
// the MM-PRI texture stays, so the new image needs no network request.
import vert from "../shaders/fullscreen.vert?raw";
import rangeMax from "../shaders/range_max.glsl?raw";
import main from "../shaders/mm_main.glsl?raw";
import mipSrc from "../shaders/mip.frag?raw";
import mopSrc from "../shaders/mop.frag?raw";
import minipSrc from "../shaders/minip.frag?raw";
import { checked, startProgram, Tex, upload, updateR16UIRows } from "../gl/context";
import { ArgMaxGrid, keysOf } from "../tf/range_max";
import { tfTable, TransferFunction } from "../tf/model";
import { MM_MODE_NAMES, registryOrder } from "../registry";

const SNIPPETS = { mip: mipSrc, mop: mopSrc, minip: minipSrc };
export type MmMode = keyof typeof SNIPPETS;
/** The MM modes, in the registry's order (one shader each). */
export const MM_MODES = registryOrder(Object.keys(SNIPPETS) as MmMode[], MM_MODE_NAMES, "MM modes");
/** The client samples a TF at most at this many entries (the grid is n × n). */
export const MAX_CLIENT_TABLE = 1024;

export function clientTableSize(tf: TransferFunction): number {
  return Math.min(tf.table_size, MAX_CLIENT_TABLE);
}

export class MmRenderer {
  private programs = new Map<MmMode, WebGLProgram>();
  private tfTex?: Tex;
  private gridTex = new Map<boolean, Tex>();
  private grids = new Map<boolean, ArgMaxGrid>();
  private table?: Float32Array;
  private tie?: string;
  mm?: Tex;
  /** MM-PRIs uploaded (tests: a frame does not upload one again). */
  uploads = 0;
  constructor(private gl: WebGL2RenderingContext) {}
  /** Programs compile on first use, or from `warm` on (compiling every mode up front delays the
   * first image). */
  private prog(m: MmMode): WebGLProgram {
    this.warm(m);
    return checked(this.gl, this.programs.get(m)!);
  }
  /** Start compiling `m`'s program now, so that its first frame need not wait for it. */
  warm(m: MmMode): void {
    if (!this.programs.has(m)) this.programs.set(m, startProgram(this.gl, vert, `#version 300 es\n${rangeMax}\n${SNIPPETS[m]}\n${main}`));
  }
  setMm(data: Float32Array, n: number): void {
    this.uploads++;
    this.mm = upload(this.gl, "rg32f", n, n, data, this.mm);
  }
  /** New TF: rebuild its table; the grids are updated on the entries that changed. */
  setTf(tf: TransferFunction): { rebuilt: number; changed: [number, number] | null } {
    const n = clientTableSize(tf);
    const table = tfTable(tf, n);
    const old = this.table;
    let changed: [number, number] | null = [0, n - 1];
    if (old && old.length === table.length && this.tie === tf.tie) {
      let lo = -1;
      let hi = -1;
      for (let i = 0; i < n; i++) {
        if (old[i * 4 + 3] !== table[i * 4 + 3]) {
          if (lo < 0) lo = i;
          hi = i;
        }
      }
      changed = lo < 0 ? null : [lo, hi];
      for (const [neg, grid] of this.grids) {
        if (changed) {
          grid.update(keysOf(table, neg), changed[0], changed[1]);
          updateR16UIRows(this.gl, this.gridTex.get(neg)!, grid.arg, 0, changed[1] + 1);
        }
      }
    } else {
      this.grids.clear();
    }
    this.table = table;
    this.tie = tf.tie;
    this.tfTex = upload(this.gl, "rgba32f", n, 1, table, this.tfTex);
    return { rebuilt: changed ? changed[1] - changed[0] + 1 : 0, changed };
  }
  private grid(negate: boolean, tie: "smaller" | "larger"): Tex {
    let g = this.grids.get(negate);
    if (!g) {
      g = new ArgMaxGrid(keysOf(this.table!, negate), tie);
      this.grids.set(negate, g);
      this.gridTex.set(negate, upload(this.gl, "r16ui", g.n, g.n, g.arg, this.gridTex.get(negate)));
    }
    return this.gridTex.get(negate)!;
  }
  gpuBytes(): number {
    let b = (this.mm?.bytes ?? 0) + (this.tfTex?.bytes ?? 0);
    for (const t of this.gridTex.values()) b += t.bytes;
    return b;
  }
  /** Bind the range-max tables of `mode` to another program `p` from texture unit `first`
   * (the off-sample MM slabs classify with them). */
  bindTables(p: WebGLProgram, mode: MmMode, tie: "smaller" | "larger", first: number): void {
    const gl = this.gl;
    if (!this.tfTex || !this.table) return;
    const negate = mode === "minip";
    // A first grid upload binds on the active unit: make that one of ours.
    gl.activeTexture(gl.TEXTURE0 + first);
    const grid = this.grid(negate, tie);
    gl.activeTexture(gl.TEXTURE0 + first);
    gl.bindTexture(gl.TEXTURE_2D, this.tfTex.tex);
    gl.uniform1i(gl.getUniformLocation(p, "u_tf"), first);
    gl.activeTexture(gl.TEXTURE0 + first + 1);
    gl.bindTexture(gl.TEXTURE_2D, grid.tex);
    gl.uniform1i(gl.getUniformLocation(p, "u_grid"), first + 1);
    gl.uniform1i(gl.getUniformLocation(p, "u_n"), this.table.length / 4);
    gl.uniform1i(gl.getUniformLocation(p, "u_larger"), tie === "larger" ? 1 : 0);
    gl.uniform1i(gl.getUniformLocation(p, "u_negate"), negate ? 1 : 0);
  }
  draw(mode: MmMode, tie: "smaller" | "larger", target: { width: number; height: number }): void {
    const gl = this.gl;
    if (!this.mm || !this.tfTex || !this.table) return;
    const negate = mode === "minip";
    const grid = this.grid(negate, tie);
    const p = this.prog(mode);
    gl.useProgram(p);
    gl.viewport(0, 0, target.width, target.height);
    const bind = (unit: number, name: string, t: Tex) => {
      gl.activeTexture(gl.TEXTURE0 + unit);
      gl.bindTexture(gl.TEXTURE_2D, t.tex);
      gl.uniform1i(gl.getUniformLocation(p, name), unit);
    };
    bind(0, "u_mm", this.mm);
    bind(1, "u_tf", this.tfTex);
    bind(2, "u_grid", grid);
    gl.uniform1i(gl.getUniformLocation(p, "u_n"), this.table.length / 4);
    gl.uniform1i(gl.getUniformLocation(p, "u_larger"), tie === "larger" ? 1 : 0);
    gl.uniform1i(gl.getUniformLocation(p, "u_negate"), negate ? 1 : 0);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }
}
