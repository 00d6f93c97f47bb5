// Views between the samples on the GPU (mirror of crates/pixelray-core/src/lsi.rs):
// * layered slab images: each slab's pre-integrated emission–absorption image is drawn by the spline
//   loop with SLAB (shaders/spline_main.glsl) into a layer of an RGBA16F texture array, recomputed on
//   a TF edit; the warp draws each layer as a quad at its slab's mid depth in the user's camera, back
//   to front with premultiplied "over" blending (shaders/lsi_warp.*), filtered as the CPU does;
// * layered MM slabs: each slab's (min, max) (shaders/mm_slab.frag) into an RG32F array, warped by
//   one pass that meets every slab quad and combines the classified texels (shaders/mm_slabs_warp.glsl).
import fullVert from "../shaders/fullscreen.vert?raw";
import warpVert from "../shaders/lsi_warp.vert?raw";
import warpFrag from "../shaders/lsi_warp.frag?raw";
import boxClip from "../shaders/box_clip.glsl?raw";
import weightedFrag from "../shaders/weighted.frag?raw";
import mmSlabFrag from "../shaders/mm_slab.frag?raw";
import mmWarp from "../shaders/mm_slabs_warp.glsl?raw";
import rangeMax from "../shaders/range_max.glsl?raw";
import mipSrc from "../shaders/mip.frag?raw";
import mopSrc from "../shaders/mop.frag?raw";
import minipSrc from "../shaders/minip.frag?raw";
import { program } from "../gl/context";
import type { SplineRenderer } from "./splines";
import type { MmMode } from "./mm";
import { cross, dot, norm, type V3 } from "../ui/sphere";

/** How the client renders views between the samples, in one place: slabs per sample, samples
 * blended, the largest angle to the nearest cached sample at which it warps (beyond it, or while
 * no sample near enough has its splines, the three orthogonal LS-PRIs render the view if the store
 * has them), and how many samples keep slab textures. From `make bench` (bench/RESULTS.md, "Views
 * between the samples", lidc_chest_ct at 512²): 32 slabs from the nearest sample keep
 * emission_absorption at ≥ 39.6 dB up to half the level-3 spacing (4.3°), better than 16 slabs
 * blended from two samples (36.5 dB) at the same texture memory; 4.5° is the largest angle measured. */
export const WARP = { slabs: 32, blend: 1, maxDeg: 4.5, keepSamples: 3 };
/** Closer than this to a sample, the sample itself is shown (degrees). */
export const ON_SAMPLE_DEG = 0.01;

/** Most slabs (lsi.rs MAX_SLABS). */
export const MAX_SLABS = 64;
/** A slab set made a band at a time (LsiRenderer.step): the layer and row it is at. */
export interface SlabJob {
  kind: "lsi" | "mm";
  set: SlabSet;
  layer: number;
  y: number;
  done: boolean;
}

/** Smallest cosine between sample and target directions a warp accepts (lsi.rs MIN_WARP_COS). */
export const MIN_WARP_COS = 0.2;

/** The volume box: grid size and spacing (x, y, z). */
export interface VolumeBox {
  dims: number[];
  spacing: number[];
}

/** An orthographic camera of the dataset (geom/camera.rs): unit direction and up, right = d × up. */
export interface Camera {
  direction: V3;
  up: V3;
  right: V3;
}

export function camera(direction: V3, up: V3): Camera {
  const d = norm(direction);
  const u = norm([up[0] - d[0] * dot(up, d), up[1] - d[1] * dot(up, d), up[2] - d[2] * dot(up, d)]);
  return { direction: d, up: u, right: cross(d, u) };
}

export function extent(b: VolumeBox): V3 {
  return [0, 1, 2].map((a) => (b.dims[a] - 1) * b.spacing[a]) as V3;
}
export const centre = (b: VolumeBox): V3 => extent(b).map((e) => e / 2) as V3;
export const radius = (b: VolumeBox): number => Math.hypot(...extent(b)) / 2;

/** lsi.rs `slab_edges`: the box corners' depth range in this view, in k equal slabs. */
export function slabEdges(b: VolumeBox, d: V3, k: number): Float32Array {
  if (!(k >= 1 && k <= MAX_SLABS)) throw new Error(`slab count ${k} must be 1..${MAX_SLABS}`);
  const e = extent(b);
  const c = centre(b);
  const r = radius(b);
  let lo = Infinity;
  let hi = -Infinity;
  for (let i = 0; i < 8; i++) {
    const corner: V3 = [i & 1 ? e[0] : 0, i & 2 ? e[1] : 0, i & 4 ? e[2] : 0];
    const t = dot([corner[0] - c[0], corner[1] - c[1], corner[2] - c[2]], d) + r;
    lo = Math.min(lo, t);
    hi = Math.max(hi, t);
  }
  return Float32Array.from({ length: k + 1 }, (_, j) => lo + ((hi - lo) * j) / k);
}

function setCamera(gl: WebGL2RenderingContext, p: WebGLProgram, b: VolumeBox, src: Camera, dst: Camera): void {
  const u = (n: string) => gl.getUniformLocation(p, n);
  gl.uniform3fv(u("u_c"), centre(b));
  gl.uniform1f(u("u_r"), radius(b));
  gl.uniform3fv(u("u_sd"), src.direction);
  gl.uniform3fv(u("u_sr"), src.right);
  gl.uniform3fv(u("u_su"), src.up);
  gl.uniform3fv(u("u_dd"), dst.direction);
  gl.uniform3fv(u("u_dr"), dst.right);
  gl.uniform3fv(u("u_du"), dst.up);
  gl.uniform3fv(u("u_ext"), extent(b));
}

function layers(gl: WebGL2RenderingContext, internal: number, n: number, k: number, linear: boolean): WebGLTexture {
  const t = gl.createTexture()!;
  gl.bindTexture(gl.TEXTURE_2D_ARRAY, t);
  gl.texStorage3D(gl.TEXTURE_2D_ARRAY, 1, internal, n, n, k);
  const f = linear ? gl.LINEAR : gl.NEAREST;
  gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MIN_FILTER, f);
  gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MAG_FILTER, f);
  gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
  gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
  return t;
}

/** One sample's slabs on the GPU: its camera, slab edges and texture array. */
export interface SlabSet {
  camera: Camera;
  edges: Float32Array;
  n: number;
  tex: WebGLTexture;
  bytes: number;
}

export class LsiRenderer {
  private fb: WebGLFramebuffer;
  private progs = new Map<string, WebGLProgram>();
  private tmp?: { tex: WebGLTexture; n: number };
  constructor(private gl: WebGL2RenderingContext, readonly box: VolumeBox) {
    this.fb = gl.createFramebuffer()!;
  }
  private prog(key: string, vert: string, frag: () => string): WebGLProgram {
    let p = this.progs.get(key);
    if (!p) {
      p = program(this.gl, vert, frag());
      this.progs.set(key, p);
    }
    return p;
  }
  /** The layered slab images of the view in `sr` (its splines and TF set), `k` slabs. */
  computeLsi(sr: SplineRenderer, cam: Camera, n: number, k: number, old?: SlabSet): SlabSet {
    const job = this.beginLsi(cam, n, k, old);
    while (!job.done) this.step(job, sr, n);
    return job.set;
  }
  /** The layered MM slabs of the view in `sr` (its splines and MM-PRI set). */
  computeMmSlabs(sr: SplineRenderer, cam: Camera, n: number, k: number, old?: SlabSet): SlabSet {
    const job = this.beginMmSlabs(cam, n, k, old);
    while (!job.done) this.step(job, sr, n);
    return job.set;
  }
  /** A slab set to be made a band at a time (`step`): its texture, nothing drawn yet. */
  beginLsi(cam: Camera, n: number, k: number, old?: SlabSet): SlabJob {
    return this.begin_(cam, n, k, old, "lsi", this.gl.RGBA16F);
  }
  beginMmSlabs(cam: Camera, n: number, k: number, old?: SlabSet): SlabJob {
    return this.begin_(cam, n, k, old, "mm", this.gl.RG32F);
  }
  private begin_(cam: Camera, n: number, k: number, old: SlabSet | undefined, kind: "lsi" | "mm", format: number): SlabJob {
    const gl = this.gl;
    const edges = slabEdges(this.box, cam.direction, k);
    const tex = old && old.n === n && old.edges.length === k + 1 ? old.tex : layers(gl, format, n, k, false);
    if (old && old.tex !== tex) gl.deleteTexture(old.tex);
    return { kind, set: { camera: cam, edges, n, tex, bytes: n * n * k * 8 }, layer: 0, y: 0, done: false };
  }
  /** The next `rows` image rows (from the top) of the job's current layer, through `sr` (its
   * view's splines, MM-PRI and TF set), under the scissor; on to the next layer at its end. */
  step(job: SlabJob, sr: SplineRenderer, rows: number): void {
    if (job.done) return;
    const gl = this.gl;
    const { n, edges, tex } = job.set;
    const j = job.layer;
    const r = Math.min(rows, n - job.y);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.fb);
    gl.framebufferTextureLayer(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, tex, 0, j);
    gl.disable(gl.BLEND);
    const whole = r === n;
    const scissored = gl.isEnabled(gl.SCISSOR_TEST);
    if (whole) gl.disable(gl.SCISSOR_TEST);
    else {
      gl.enable(gl.SCISSOR_TEST);
      gl.scissor(0, n - job.y - r, n, r);
    }
    if (job.kind === "lsi") {
      sr.draw("emission_absorption", { width: n, height: n }, [edges[j], edges[j + 1]]);
    } else {
      const k = edges.length - 1;
      const p = this.prog(`mmslab${sr.defines}`, fullVert, () => `#version 300 es\n${sr.defines}precision highp float;\nprecision highp int;\n${mmSlabFrag}`);
      gl.useProgram(p);
      sr.bindViewTextures(p);
      const ed = new Float32Array(65);
      ed.set(edges);
      gl.uniform1fv(gl.getUniformLocation(p, "u_edges"), ed);
      gl.uniform1i(gl.getUniformLocation(p, "u_k"), k);
      gl.uniform1i(gl.getUniformLocation(p, "u_tile"), sr.tileUniforms.tile);
      gl.uniform1i(gl.getUniformLocation(p, "u_tiles_per_row"), sr.tileUniforms.tilesPerRow);
      gl.viewport(0, 0, n, n);
      gl.uniform1i(gl.getUniformLocation(p, "u_j"), j);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
    }
    if (scissored) gl.enable(gl.SCISSOR_TEST);
    else gl.disable(gl.SCISSOR_TEST);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    job.y += r;
    if (job.y >= n) {
      job.y = 0;
      job.layer++;
      job.done = job.layer >= edges.length - 1;
    }
  }
  /** Read back slab `j` (image row 0 first), for tests. */
  readSlab(s: SlabSet, j: number, channels: 2 | 4): Float32Array {
    const gl = this.gl;
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.fb);
    gl.framebufferTextureLayer(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, s.tex, 0, j);
    const px = new Float32Array(s.n * s.n * 4);
    gl.readPixels(0, 0, s.n, s.n, gl.RGBA, gl.FLOAT, px);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    const out = new Float32Array(s.n * s.n * channels);
    for (let y = 0; y < s.n; y++)
      for (let x = 0; x < s.n; x++)
        for (let c = 0; c < channels; c++) out[(y * s.n + x) * channels + c] = px[((s.n - 1 - y) * s.n + x) * 4 + c];
    return out;
  }
  private warpOne(s: SlabSet, dst: Camera, w: number, h: number): void {
    const gl = this.gl;
    const p = this.prog("warp", warpVert, () => `#version 300 es\nprecision highp float;\nprecision highp sampler2DArray;\n${boxClip}\n${warpFrag}`);
    gl.useProgram(p);
    gl.viewport(0, 0, w, h);
    setCamera(gl, p, this.box, s.camera, dst);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, s.tex);
    gl.uniform1i(gl.getUniformLocation(p, "u_slabs"), 0);
    gl.uniform1i(gl.getUniformLocation(p, "u_n"), s.n);
    gl.uniform2f(gl.getUniformLocation(p, "u_target"), w, h);
    gl.enable(gl.BLEND);
    gl.blendEquation(gl.FUNC_ADD);
    gl.blendFunc(gl.ONE, gl.ONE_MINUS_SRC_ALPHA);
    const k = s.edges.length - 1;
    // Back to front: the slab order is the target's depth order while cos > 0.
    for (let j = k - 1; j >= 0; j--) {
      gl.uniform1f(gl.getUniformLocation(p, "u_tmid"), 0.5 * (s.edges[j] + s.edges[j + 1]));
      gl.uniform1i(gl.getUniformLocation(p, "u_layer"), j);
      gl.drawArrays(gl.TRIANGLES, 0, 6);
    }
    gl.disable(gl.BLEND);
  }
  /** The sources a warp to `dst` accepts and their weight sum; binds and clears the target. */
  private begin(sources: { slabs: SlabSet; weight: number }[], dst: Camera, target: { width: number; height: number; fb?: WebGLFramebuffer | null }) {
    const gl = this.gl;
    const use = sources.filter((s) => s.weight > 0 && dot(s.slabs.camera.direction, dst.direction) >= MIN_WARP_COS);
    const wsum = use.reduce((a, s) => a + s.weight, 0);
    const out = target.fb ?? null;
    gl.bindFramebuffer(gl.FRAMEBUFFER, out);
    gl.viewport(0, 0, target.width, target.height);
    gl.clearColor(0, 0, 0, 0);
    gl.clear(gl.COLOR_BUFFER_BIT);
    return { use, wsum, out };
  }
  /** Warp and blend samples' slab images into the bound framebuffer (cleared here). */
  warpLsi(sources: { slabs: SlabSet; weight: number }[], dst: Camera, target: { width: number; height: number; fb?: WebGLFramebuffer | null }): void {
    const gl = this.gl;
    const { use, wsum, out } = this.begin(sources, dst, target);
    if (use.length === 1) {
      this.warpOne(use[0].slabs, dst, target.width, target.height);
      return;
    }
    // Several samples: each warped into a float target, then added with its weight.
    const n = target.width;
    if (!this.tmp || this.tmp.n !== n) {
      if (this.tmp) gl.deleteTexture(this.tmp.tex);
      const t = gl.createTexture()!;
      gl.bindTexture(gl.TEXTURE_2D, t);
      gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGBA32F, n, target.height);
      this.tmp = { tex: t, n };
    }
    const add = this.prog("weighted", fullVert, () => weightedFrag);
    for (const s of use) {
      gl.bindFramebuffer(gl.FRAMEBUFFER, this.fb);
      gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, this.tmp.tex, 0);
      gl.clear(gl.COLOR_BUFFER_BIT);
      this.warpOne(s.slabs, dst, target.width, target.height);
      gl.bindFramebuffer(gl.FRAMEBUFFER, out);
      gl.useProgram(add);
      gl.viewport(0, 0, target.width, target.height);
      gl.activeTexture(gl.TEXTURE0);
      gl.bindTexture(gl.TEXTURE_2D, this.tmp.tex);
      gl.uniform1i(gl.getUniformLocation(add, "u_img"), 0);
      gl.uniform1f(gl.getUniformLocation(add, "u_w"), s.weight / wsum);
      gl.enable(gl.BLEND);
      gl.blendFunc(gl.ONE, gl.ONE);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
      gl.disable(gl.BLEND);
    }
  }
  /** Off-sample mip / mop / minip from MM slabs into the bound framebuffer. `tables(p)` binds the
   * range-max tables (MmRenderer.bindTables) from texture unit 1 on. */
  warpMm(mode: MmMode, sources: { slabs: SlabSet; weight: number }[], dst: Camera, target: { width: number; height: number; fb?: WebGLFramebuffer | null },
         tables: (p: WebGLProgram, firstUnit: number) => void): void {
    const gl = this.gl;
    const snippet = { mip: mipSrc, mop: mopSrc, minip: minipSrc }[mode];
    const p = this.prog(`mmwarp_${mode}`, fullVert, () => `#version 300 es\n${rangeMax}\n${snippet}\n${boxClip}\n${mmWarp}`);
    const { use, wsum } = this.begin(sources, dst, target);
    for (const s of use) {
      gl.useProgram(p);
      setCamera(gl, p, this.box, s.slabs.camera, dst);
      gl.activeTexture(gl.TEXTURE0);
      gl.bindTexture(gl.TEXTURE_2D_ARRAY, s.slabs.tex);
      gl.uniform1i(gl.getUniformLocation(p, "u_slabs"), 0);
      tables(p, 1);
      const k = s.slabs.edges.length - 1;
      const mids = new Float32Array(64);
      for (let j = 0; j < k; j++) mids[j] = 0.5 * (s.slabs.edges[j] + s.slabs.edges[j + 1]);
      gl.uniform1fv(gl.getUniformLocation(p, "u_mid"), mids);
      gl.uniform1i(gl.getUniformLocation(p, "u_k"), k);
      gl.uniform1i(gl.getUniformLocation(p, "u_mode"), mode === "mip" ? 0 : mode === "mop" ? 1 : 2);
      // Weighted sum of the samples' results: blend constant = the weight.
      gl.enable(gl.BLEND);
      gl.blendColor(0, 0, 0, s.weight / wsum);
      gl.blendFunc(gl.CONSTANT_ALPHA, gl.ONE);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
      gl.disable(gl.BLEND);
    }
  }
}
