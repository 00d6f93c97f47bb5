// Spline modes on the GPU: the loop of shaders/spline_main.glsl with one file per mode, mirroring
// crates/pixelray-core/src/render/{emission_absorption,emission,absorption,average}.rs. The splines stay
// on the GPU across TF edits; an edit rebuilds the mode's tables only.
import vert from "../shaders/fullscreen.vert?raw";
import main from "../shaders/spline_main.glsl?raw";
import tables from "../shaders/tables.glsl?raw";
import rangeMax from "../shaders/range_max.glsl?raw";
import eaSrc from "../shaders/emission_absorption.frag?raw";
import emSrc from "../shaders/emission.frag?raw";
import abSrc from "../shaders/absorption.frag?raw";
import avSrc from "../shaders/average.frag?raw";
import walk from "../shaders/walk.glsl?raw";
import depth from "../shaders/depth.glsl?raw";
import lmipSrc from "../shaders/lmip.frag?raw";
import dsSimpleSrc from "../shaders/dsmip_simple.frag?raw";
import dsSrc from "../shaders/dsmip.frag?raw";
import type { TfPoint } from "../tf/model";
import { depthPoints, isDecreasing, type DepthFunction, DEPTH_PRESETS } from "../tf/depth";
import { checked, program, startProgram, upload, type Format, type Tex } from "../gl/context";
import { KNOT_TEX_WIDTH, medianSegmentLength, tiledStack, type Splines } from "../api/splines";
import { LS_MODE_NAMES, RENDER_DEFAULTS, registryOrder } from "../registry";

/** The two texture layouts of seed §8.4. */
export type Layout = "compact" | "tiled";
import { preintegrate } from "../tf/preint";
import { ArgMaxGrid, keysOf } from "../tf/range_max";
import { EXTINCTION, GLOW, integralTables, OPACITY, type Channels } from "../tf/integrals";

const SNIPPETS = {
  emission_absorption: eaSrc, emission: emSrc, absorption: abSrc, average: avSrc, lmip: lmipSrc, dsmip_simple: dsSimpleSrc, dsmip: dsSrc,
};
export type SplineMode = keyof typeof SNIPPETS;
/** The spline modes, in the registry's order (one shader each). */
export const SPLINE_MODES = registryOrder(Object.keys(SNIPPETS) as SplineMode[], LS_MODE_NAMES, "spline modes");
const CHANNELS: Partial<Record<SplineMode, Channels>> = { emission: GLOW, absorption: EXTINCTION, average: OPACITY };

/** Levels of the draft pre-integration table (`draft`): 16× fewer entries than 256. */
export const DRAFT_LEVELS = 64;

export class SplineRenderer {
  private progs = new Map<string, WebGLProgram>();
  private tiling = { tile: 16, tilesPerRow: 64 };
  private knots?: Tex;
  private index?: Tex;
  private mm?: Tex;
  private tabs = new Map<string, Tex>();
  private tfKey = new Map<SplineMode, "draft" | "full">();
  /** Draw emission–absorption from a draft pre-integration table (DRAFT_LEVELS², built in a
   * fraction of the time) until this is false again: frames while a TF point is dragged, which
   * are refined at full resolution, with the full table, once the pointer rests. */
  draft = false;
  /** The levels of the pre-integration table uploaded. */
  private preM = 0;
  lref = 1;
  m = 256;
  atLevels = false;
  constructor(
    private gl: WebGL2RenderingContext,
    readonly layout: Layout = "compact",
  ) {}
  /** Views uploaded (setView) and TF tables built (a mode's, per draw that needed them): what a
   * frame should not redo (tests). */
  readonly work = { uploads: 0, builds: 0 };
  /** Programs compile on first use, or from `warm` on. */
  private prog(mode: SplineMode, slab = false): WebGLProgram {
    this.warm(mode, slab);
    return checked(this.gl, this.progs.get(slab ? `${mode}:slab` : mode)!);
  }
  /** Start compiling `mode`'s program now, so that its first frame need not wait for it. */
  warm(mode: SplineMode, slab = false): void {
    const key = slab ? `${mode}:slab` : mode;
    if (this.progs.has(key)) return;
    const defs = (this.layout === "tiled" ? "#define TILED\n" : "") + (slab ? "#define SLAB\n" : "");
    const header = `#version 300 es\n${defs}precision highp float;\nprecision highp int;\n${rangeMax}\n${tables}\n${walk}\n${depth}\n`;
    this.progs.set(key, startProgram(this.gl, vert, `${header}${SNIPPETS[mode]}\n${main}`));
  }
  private upload(name: string, format: Format, w: number, h: number, data: ArrayBufferView): Tex {
    const t = upload(this.gl, format, w, h, data, this.tabs.get(name));
    this.tabs.set(name, t);
    return t;
  }
  /** A view's splines and MM-PRI; `levels` when its scalars are multiples of 1 / (levels − 1). */
  setView(s: Splines, mm: Float32Array, diameter: number, opts: { lref?: number; levels?: number } = {}): void {
    this.work.uploads++;
    if (this.layout === "tiled") {
      const st = tiledStack(s, this.tiling.tile, this.tiling.tilesPerRow);
      this.knots = this.upload("knots", "rg32f", st.width, st.height, st.atlas);
      this.index = this.upload("index", "rg32ui", s.n, s.n, st.index);
    } else {
      const k = s.knots.length / 2;
      const rows = Math.max(1, Math.ceil(k / KNOT_TEX_WIDTH));
      const padded = new Float32Array(rows * KNOT_TEX_WIDTH * 2);
      padded.set(s.knots);
      this.knots = this.upload("knots", "rg32f", KNOT_TEX_WIDTH, rows, padded);
      this.index = this.upload("index", "rg32ui", s.n, s.n, s.index);
    }
    this.mm = this.upload("mm", "rg32f", s.n, s.n, mm);
    this.diameter = diameter;
    const lref = opts.lref ?? medianSegmentLength(s, diameter);
    const at = opts.levels !== undefined && opts.levels <= 256;
    if (at !== this.atLevels) {
      this.tfKey.delete("emission_absorption");
      if (this.preAlt) this.preAlt.lref = NaN;
    }
    this.atLevels = at;
    if (at) this.m = opts.levels!;
    this.setLref(lref);
  }
  /** The pre-integration reference length (world units), without a view (ortho3 renders). The
   * table of the length before is kept beside the current one: a drag's reduced frames and their
   * full-resolution refinement step through the volume at two lengths, and alternating between
   * them must not build the table (most of a frame's time on a software GPU) on each change. */
  setLref(lref: number): void {
    if (lref === this.lref) return;
    const cur = this.tabs.get("pre");
    const full = this.tfKey.get("emission_absorption") === "full";
    const alt = this.preAlt;
    if (alt && alt.lref === lref && alt.m === this.m) {
      // Swap: the kept table is this length's; the current one is kept in its place.
      this.tabs.set("pre", alt.tex);
      this.preAlt = cur && { lref: full ? this.lref : NaN, m: this.preM, tex: cur };
      this.preM = alt.m;
      this.tfKey.set("emission_absorption", "full");
    } else {
      this.tfKey.delete("emission_absorption");
      if (cur && full) {
        // The current table is kept; the new length's is built into the other texture (if any).
        if (alt) this.tabs.set("pre", alt.tex);
        else this.tabs.delete("pre");
        this.preAlt = { lref: this.lref, m: this.preM, tex: cur };
      }
    }
    this.lref = lref;
  }
  /** The emission–absorption table of the reference length before (`setLref`), with its levels. */
  private preAlt?: { lref: number; m: number; tex: Tex };
  diameter = 1;
  depth: DepthFunction = DEPTH_PRESETS.ramp;
  lmipThreshold = RENDER_DEFAULTS.lmip_threshold;
  /** lmip: the fall below the running peak that ends the search (render/lmip.rs). */
  lmipProminence = RENDER_DEFAULTS.lmip_prominence;
  private points: TfPoint[] = [];
  /** A TF edit: the mode's tables are rebuilt on the next draw. */
  setTf(table: Float32Array, tie: "smaller" | "larger", density: number, m?: number, points?: TfPoint[]): void {
    this.table = { table, tie, density };
    if (points) this.points = points;
    if (m !== undefined && !this.atLevels) this.m = m;
    this.tfKey.clear();
    if (this.preAlt) this.preAlt.lref = NaN; // of the TF before: its texture is only reused
  }
  private table?: { table: Float32Array; tie: "smaller" | "larger"; density: number };
  private grid?: ArgMaxGrid;
  private prepare(mode: SplineMode): void {
    const have = this.tfKey.get(mode);
    if (have === "full" || (have === "draft" && this.draft) || !this.table) return;
    const gl = this.gl;
    const { table, tie, density } = this.table;
    this.work.builds++;
    const n = table.length / 4;
    this.upload("tf", "rgba32f", n, 1, table);
    if (mode === "lmip" || mode === "dsmip_simple") {
      // The arg-max grid is updated in place on the entries an edit changed (seed §7.2.3).
      const key = keysOf(table, false);
      const g = this.grid;
      if (g && g.n === n && g.tie === tie) {
        let lo = -1;
        let hi = -1;
        for (let i = 0; i < n; i++)
          if (key[i] !== g.key[i]) {
            if (lo < 0) lo = i;
            hi = i;
          }
        if (lo >= 0) {
          g.update(key, lo, hi);
          const t = this.tabs.get("grid")!;
          gl.bindTexture(gl.TEXTURE_2D, t.tex);
          gl.pixelStorei(gl.UNPACK_ALIGNMENT, 2);
          gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, n, hi + 1, gl.RED_INTEGER, gl.UNSIGNED_SHORT, g.arg.subarray(0, (hi + 1) * n));
        }
      } else {
        this.grid = new ArgMaxGrid(key, tie);
        this.upload("grid", "r16ui", n, n, this.grid.arg);
      }
    }
    if (mode === "dsmip") {
      const k = new Float32Array(this.points.length * 8);
      this.points.forEach((p, i) => {
        k[i * 8] = p[0];
        k.set([p[1], p[2], p[3], p[4]], i * 8 + 4);
      });
      this.upload("tfk", "rgba32f", Math.max(1, this.points.length * 2), 1, k);
    }
    if (mode === "emission_absorption") {
      this.preM = this.draft ? Math.min(this.m, DRAFT_LEVELS) : this.m;
      this.upload("pre", "rgba32f", this.preM, this.preM, preintegrate(table, density, this.preM, this.lref));
    } else if (CHANNELS[mode]) {
      const { val, cum } = integralTables(table, density, CHANNELS[mode]!);
      this.upload(`val_${mode}`, "rgba32f", n, 1, val);
      this.upload(`cum_${mode}`, "rgba32f", n, 1, cum);
    }
    this.tfKey.set(mode, this.draft && mode === "emission_absorption" ? "draft" : "full");
  }
  /** Bytes of the view's textures (knot + index + MM), the per-view GPU cost of this layout. */
  viewBytes(): number {
    return (this.knots?.bytes ?? 0) + (this.index?.bytes ?? 0) + (this.mm?.bytes ?? 0);
  }
  gpuBytes(): number {
    let b = 0;
    for (const t of this.tabs.values()) b += t.bytes;
    return b + (this.preAlt?.tex.bytes ?? 0);
  }
  ready(): boolean {
    return !!this.knots && !!this.table;
  }
  /** Draw `mode` into the bound framebuffer; with `slab`, only the ray parts inside that depth
   * range `[t0, t1)` (one layered slab image, renderers/lsi.ts). */
  draw(mode: SplineMode, target: { width: number; height: number }, slab?: [number, number]): void {
    if (!this.knots || !this.index || !this.mm || !this.table) return;
    const p = this.prog(mode, slab !== undefined);
    this.run(mode, p, target, (unit) => {
      unit = this.bindViewTextures(p, unit);
      if (slab) this.gl.uniform2f(this.gl.getUniformLocation(p, "u_slab"), slab[0], slab[1]);
      return unit;
    }, !slab);
  }
  /** Draw `mode` with another per-pixel loop `main` (same hooks and tables), e.g. the orthogonal
   * LS-PRIs' (renderers/ortho3.ts); `setup` binds its own textures from the unit it is given. */
  drawWith(mode: SplineMode, key: string, defines: string, main: string, target: { width: number; height: number }, setup: (p: WebGLProgram, unit: number) => number): void {
    if (!this.table) return;
    const id = `${mode}:${key}`;
    let p = this.progs.get(id);
    if (!p) {
      p = program(this.gl, vert, `#version 300 es\n${defines}precision highp float;\nprecision highp int;\n${rangeMax}\n${tables}\n${walk}\n${depth}\n${SNIPPETS[mode]}\n${main}`);
      this.progs.set(id, p);
    }
    const q = p;
    this.run(mode, q, target, (unit) => setup(q, unit), false);
  }
  private run(mode: SplineMode, p: WebGLProgram, target: { width: number; height: number }, setup: (unit: number) => number, atLevels: boolean): void {
    const gl = this.gl;
    if (!this.table) return;
    // Uploads first: they bind to the active texture unit.
    gl.activeTexture(gl.TEXTURE0);
    this.prepare(mode);
    const dp = depthPoints(this.depth);
    this.upload("depth", "rg32f", dp.length, 1, new Float32Array(dp.flat()));
    gl.useProgram(p);
    gl.viewport(0, 0, target.width, target.height);
    const unit = setup(0);
    this.bindTables(p, mode, unit);
    gl.uniform1i(gl.getUniformLocation(p, "u_dn"), dp.length);
    gl.uniform1i(gl.getUniformLocation(p, "u_ddec"), isDecreasing(dp) ? 1 : 0);
    gl.uniform1f(gl.getUniformLocation(p, "u_inv_diam"), Math.fround(1 / this.diameter));
    gl.uniform1f(gl.getUniformLocation(p, "u_thr"), this.lmipThreshold);
    gl.uniform1f(gl.getUniformLocation(p, "u_prom"), this.lmipProminence);
    gl.uniform1i(gl.getUniformLocation(p, "u_tfn"), this.points.length);
    gl.uniform1i(gl.getUniformLocation(p, "u_larger"), this.table.tie === "larger" ? 1 : 0);
    gl.uniform1i(gl.getUniformLocation(p, "u_negate"), 0);
    gl.uniform1i(gl.getUniformLocation(p, "u_tile"), this.tiling.tile);
    gl.uniform1i(gl.getUniformLocation(p, "u_tiles_per_row"), this.tiling.tilesPerRow);
    const n = this.table.table.length / 4;
    gl.uniform1i(gl.getUniformLocation(p, "u_n"), n);
    gl.uniform1i(gl.getUniformLocation(p, "u_vn"), n);
    gl.uniform1i(gl.getUniformLocation(p, "u_m"), mode === "emission_absorption" ? this.preM : this.m);
    gl.uniform1f(gl.getUniformLocation(p, "u_lref"), this.lref);
    // Slab ends and reconstructed samples are interpolated scalars, off the 8-bit levels: there the
    // pre-integration table is read bilinearly.
    gl.uniform1i(gl.getUniformLocation(p, "u_at_levels"), this.atLevels && atLevels ? 1 : 0);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }
  /** Bind the view's knot, index and MM-PRI textures to `p` from unit 0; returns the next unit. */
  bindViewTextures(p: WebGLProgram, first = 0): number {
    this.gl.useProgram(p);
    let unit = first;
    for (const [name, key] of [["u_knots", "knots"], ["u_index", "index"], ["u_mm", "mm"]] as const) unit = this.bindTex(p, name, key, unit);
    return unit;
  }
  private bindTex(p: WebGLProgram, name: string, key: string, unit: number): number {
    const gl = this.gl;
    const t = key === "knots" ? this.knots : key === "index" ? this.index : key === "mm" ? this.mm : this.tabs.get(key);
    const loc = gl.getUniformLocation(p, name);
    if (!t || loc === null) return unit;
    gl.activeTexture(gl.TEXTURE0 + unit);
    gl.bindTexture(gl.TEXTURE_2D, t.tex);
    gl.uniform1i(loc, unit);
    return unit + 1;
  }
  /** Bind the TF tables `mode` reads (after its view textures). */
  private bindTables(p: WebGLProgram, mode: SplineMode, first: number): number {
    let unit = first;
    const pairs: [string, string][] = [["u_tf", "tf"], ["u_pre", "pre"], ["u_val", `val_${mode}`], ["u_cum", `cum_${mode}`], ["u_grid", "grid"],
      ["u_tfk", "tfk"], ["u_depth", "depth"]];
    for (const [name, key] of pairs) unit = this.bindTex(p, name, key, unit);
    return unit;
  }
  /** The layout's `#define`s, for programs that read this renderer's knot textures. */
  get defines(): string {
    return this.layout === "tiled" ? "#define TILED\n" : "";
  }
  get tileUniforms(): { tile: number; tilesPerRow: number } {
    return this.tiling;
  }
}
