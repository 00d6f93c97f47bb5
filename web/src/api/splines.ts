// LS-PRI layout helpers (docs/store-format.md): tile-major knot order, per-pixel offsets, depth decoding,
// and the seed's compact 2D knot texture + index texture (§8.4.2).

/** Row-major pixel indices in tile-major order (mirror of pri::tile_order). */
export function tileOrder(n: number, tile: number): Uint32Array {
  const nt = Math.ceil(n / tile);
  const out = new Uint32Array(n * n);
  let k = 0;
  for (let ty = 0; ty < nt; ty++)
    for (let tx = 0; tx < nt; tx++)
      for (let iy = ty * tile; iy < Math.min((ty + 1) * tile, n); iy++)
        for (let ix = tx * tile; ix < Math.min((tx + 1) * tile, n); ix++) out[k++] = iy * n + ix;
  return out;
}

export interface Splines {
  n: number;
  /** (t, s) per knot, tile-major. */
  knots: Float32Array;
  /** Per pixel, row-major: first knot, count. */
  index: Uint32Array;
}

/** Decode stored codes: t are per-pixel differences (the first absolute) × quantum, s codes × scale. */
export function decodeSplines(n: number, tile: number, counts: ArrayLike<number>, tCodes: ArrayLike<number>, sCodes: ArrayLike<number>,
                              tQuantum: number, sScale: number): Splines {
  return { n, ...decodeKnots(tileOrder(n, tile), counts, tCodes, sCodes, tQuantum, sScale) };
}

/** The knot decoding of every stored spline: pixels in storage `order`, each pixel's depth codes
 * delta-coded (the first absolute) × `tUnit`, scalar codes × `sScale`; the index is per pixel
 * (first knot, count) in pixel order. */
export function decodeKnots(order: ArrayLike<number>, counts: ArrayLike<number>, tCodes: ArrayLike<number>, sCodes: ArrayLike<number>,
                            tUnit: number, sScale: number, wide?: ArrayLike<number>): { knots: Float32Array; index: Uint32Array } {
  const ks = new KnotStream(order, counts, tCodes.length, tUnit, sScale, wide);
  ks.depths(0, tCodes);
  ks.scalars(0, sCodes);
  return { knots: ks.knots, index: ks.index };
}

/** `decodeKnots` a chunk of codes at a time, so that a view's knots decode while its later
 * chunks are still being decompressed: scalar chunks in any order, depth chunks in knot order
 * (a pixel's depth codes run on across a chunk's end). */
export class KnotStream {
  /** (t, s) per knot, in storage order. */
  readonly knots: Float32Array;
  /** Per pixel, row-major: first knot, count. */
  readonly index: Uint32Array;
  /** First knot of each pixel in storage order, then the total. */
  private readonly starts: Uint32Array;
  private readonly scale: number;
  private next = 0;
  private pixel = -1;
  private code = 0;

  /** Format 5 (docs/store-format.md, "Depth codes"): the depth codes are a byte each, and a byte
   * of ESCAPE stands for the next code of `wide`, the codes that do not fit a byte, in knot order
   * (given here or by `setWide` before the first depths). */
  private w = 0;
  constructor(order: ArrayLike<number>, counts: ArrayLike<number>, readonly total: number, private readonly tUnit: number, sScale: number,
              private wide?: ArrayLike<number>) {
    const np = order.length;
    this.index = new Uint32Array(np * 2);
    this.starts = new Uint32Array(np + 1);
    let k = 0;
    for (let i = 0; i < np; i++) {
      const p = order[i];
      const c = counts[p];
      this.starts[i] = k;
      this.index[2 * p] = k;
      this.index[2 * p + 1] = c;
      k += c;
    }
    this.starts[np] = k;
    if (k !== total) throw new Error(`the view's knot counts add up to ${k} knots but its knot arrays hold ${total}: the store is corrupt`);
    this.knots = new Float32Array(total * 2);
    // A Float32Array store rounds to f32, and the f64 product of two f32 values is exact, so
    // `code × scale` stored here is the core's f32 product `f32(code) × f32(scale)` bit for bit.
    this.scale = Math.fround(sScale);
  }

  /** Format 5: the codes that the depth bytes of ESCAPE stand for, before the first `depths`. */
  setWide(wide: ArrayLike<number>): void {
    if (this.next > 0) throw new Error("the whole depth codes come after the first depth codes");
    this.wide = wide;
  }

  /** The next depth code stored whole. */
  private whole(): number {
    if (this.w >= this.wide!.length) throw new Error(`more depth codes are escaped than the ${this.wide!.length} stored whole: the store is corrupt`);
    return this.wide![this.w++];
  }

  /** Scalar codes of knots k0, k0 + 1, …; codes past the last knot (a chunk's padding) are ignored. */
  scalars(k0: number, codes: ArrayLike<number>): void {
    const end = Math.min(this.total, k0 + codes.length);
    const knots = this.knots;
    const scale = this.scale;
    for (let k = k0; k < end; k++) knots[2 * k + 1] = codes[k - k0] * scale;
  }

  /** Depth codes of knots k0, k0 + 1, …, where k0 is the first knot not yet given a depth. */
  depths(k0: number, codes: ArrayLike<number>): void {
    if (k0 !== this.next) throw new Error(`depth codes from knot ${k0}, expected ${this.next}`);
    const end = Math.min(this.total, k0 + codes.length);
    const { knots, starts, tUnit, wide } = this;
    let { pixel, code } = this;
    let pixelEnd = pixel < 0 ? 0 : starts[pixel + 1];
    let k = k0;
    while (k < end) {
      if (k === pixelEnd) {
        do {
          pixel++;
          pixelEnd = starts[pixel + 1];
        } while (pixelEnd === k);
        code = 0;
      }
      const stop = Math.min(pixelEnd, end);
      for (; k < stop; k++) {
        const c = codes[k - k0];
        code += c === ESCAPE && wide ? this.whole() : c;
        knots[2 * k] = code * tUnit;
      }
    }
    if (wide && end === this.total && this.w !== wide.length)
      throw new Error(`${this.w} depth codes are escaped but ${wide.length} are stored whole: the store is corrupt`);
    this.next = end;
    this.pixel = pixel;
    this.code = code;
  }
}

/** Format 5's byte of a depth code stored whole beside (store/format.py `T_ESCAPE`). */
export const ESCAPE = 255;

/** The splines of the antipodal view (mirror of pri::antipode_ls): the view along −d with the
 * same up sees the same rays reversed, its image mirrored left to right. Pixel (x, y) takes the
 * list of pixel (n − 1 − x, y), its knots reversed at `diameter − t` (in f32, clamped at 0, as
 * the core computes them); the knots are reversed in place and the index remapped. */
export function antipodeSplines(s: Splines, diameter: number): Splines {
  const { n, knots } = s;
  const d = Math.fround(diameter);
  const index = new Uint32Array(n * n * 2);
  for (let y = 0; y < n; y++)
    for (let x = 0; x < n; x++) {
      const p = y * n + x;
      const q = y * n + (n - 1 - x);
      const o = s.index[2 * q];
      const c = s.index[2 * q + 1];
      index[2 * p] = o;
      index[2 * p + 1] = c;
    }
  for (let p = 0; p < n * n; p++) {
    const o = s.index[2 * p];
    const c = s.index[2 * p + 1];
    for (let i = 0, j = c - 1; i <= j; i++, j--) {
      const ti = Math.max(0, Math.fround(d - knots[2 * (o + j)]));
      const si = knots[2 * (o + j) + 1];
      const tj = Math.max(0, Math.fround(d - knots[2 * (o + i)]));
      const sj = knots[2 * (o + i) + 1];
      knots[2 * (o + i)] = ti;
      knots[2 * (o + i) + 1] = si;
      knots[2 * (o + j)] = tj;
      knots[2 * (o + j) + 1] = sj;
    }
  }
  return { n, knots, index };
}

/** A view's splines from its two layers (store format 4; mirror of pri::layers::merge_layers):
 * per pixel, the base layer's and the refinement layer's knots merged by depth, a base knot
 * first at equal depths; the knots in the storage `order` of pixels, as both layers hold them. */
export function mergeLayers(order: ArrayLike<number>, base: Splines, refine: Splines): Splines {
  const n = base.n;
  if (refine.n !== n) throw new Error(`the base layer is ${n}² but the refinement layer ${refine.n}²: the store is corrupt`);
  const knots = new Float32Array(base.knots.length + refine.knots.length);
  const index = new Uint32Array(n * n * 2);
  const b = base.knots;
  const r = refine.knots;
  let w = 0;
  for (let q = 0; q < order.length; q++) {
    const p = order[q];
    let i = base.index[2 * p];
    const ie = i + base.index[2 * p + 1];
    let j = refine.index[2 * p];
    const je = j + refine.index[2 * p + 1];
    index[2 * p] = w;
    index[2 * p + 1] = ie - i + (je - j);
    while (i < ie || j < je) {
      if (j === je || (i < ie && b[2 * i] <= r[2 * j])) {
        knots[2 * w] = b[2 * i];
        knots[2 * w + 1] = b[2 * i + 1];
        i++;
      } else {
        knots[2 * w] = r[2 * j];
        knots[2 * w + 1] = r[2 * j + 1];
        j++;
      }
      w++;
    }
  }
  return { n, knots, index };
}

/** The MM-PRI of the antipodal view ((min, max) pairs, row-major): each row reversed. */
export function antipodeMm(mm: Float32Array, n: number): Float32Array {
  const out = new Float32Array(mm.length);
  for (let y = 0; y < n; y++)
    for (let x = 0; x < n; x++) {
      const p = 2 * (y * n + x);
      const q = 2 * (y * n + n - 1 - x);
      out[p] = mm[q];
      out[p + 1] = mm[q + 1];
    }
  return out;
}

/** Splines from already-decoded counts (N×N) and tile-major knots (K×2), as the goldens hold them. */
export function splinesFrom(n: number, tile: number, counts: ArrayLike<number>, knots: Float32Array): Splines {
  const order = tileOrder(n, tile);
  const index = new Uint32Array(n * n * 2);
  let k = 0;
  for (const p of order) {
    index[2 * p] = k;
    index[2 * p + 1] = counts[p];
    k += counts[p];
  }
  return { n, knots, index };
}

/** The median non-zero segment length over every 7th pixel (mirror of render::median_segment_length):
 * the element at ⌊len/2⌋ of the sorted lengths, found by selection (a view has ~10⁶ of them, and
 * sorting them took most of a new view's time on the page's thread). */
export function medianSegmentLength(s: Splines, diameter: number): number {
  let len = 0;
  for (let p = 0; p < s.n * s.n; p += 7) len += Math.max(0, s.index[2 * p + 1] - 1);
  const l = new Float32Array(len);
  let k = 0;
  for (let p = 0; p < s.n * s.n; p += 7) {
    const o = s.index[2 * p];
    const c = s.index[2 * p + 1];
    for (let j = 1; j < c; j++) {
      const d = Math.fround(s.knots[2 * (o + j)] - s.knots[2 * (o + j - 1)]);
      if (d > 0) l[k++] = d;
    }
  }
  if (k === 0) return diameter / 512;
  return select(l.subarray(0, k), k >> 1);
}

/** The k-th smallest of `a` (reordering it): quickselect with a median-of-three pivot and a
 * three-way partition, so runs of equal values (quantised depths) take one pass. */
export function select(a: Float32Array, k: number): number {
  let lo = 0;
  let hi = a.length - 1;
  while (lo < hi) {
    const x = a[lo], y = a[(lo + hi) >> 1], z = a[hi];
    const pivot = x < y ? (y < z ? y : x < z ? z : x) : x < z ? x : y < z ? z : y;
    let lt = lo, i = lo, gt = hi;
    while (i <= gt) {
      const v = a[i];
      if (v < pivot) {
        a[i++] = a[lt];
        a[lt++] = v;
      } else if (v > pivot) {
        a[i] = a[gt];
        a[gt--] = v;
      } else i++;
    }
    // [lo, lt) < pivot = [lt, gt] < (gt, hi]
    if (k < lt) hi = lt - 1;
    else if (k > gt) lo = gt + 1;
    else return pivot;
  }
  return a[k];
}

/** Width of the knot texture: knots fill rows of this many texels. */
export const KNOT_TEX_WIDTH = 4096;

/** The seed's tiled 2D texture stack (§8.4.1), empty tiles removed: layer k holds every pixel's k-th
 * knot at its pixel; the image is cut into `tile × tile` tiles and, per tile, only the layers that
 * hold a knot there are kept, consecutively (a tile run). Runs are packed into an atlas of
 * `tilesPerRow` tiles per row, in image order of their tiles. The index holds, per pixel, the atlas
 * tile of its first knot and its knot count: knot j sits at the same place in tile (first + j). */
export interface TiledStack {
  tile: number;
  tilesPerRow: number;
  atlas: Float32Array; // RG32F, (tilesPerRow · tile) × (rows · tile)
  width: number;
  height: number;
  index: Uint32Array; // per pixel, row-major: first atlas tile, count
  tiles: number;
}

export function tiledStack(s: Splines, tile: number, tilesPerRow = 64): TiledStack {
  const n = s.n;
  const nt = Math.ceil(n / tile);
  // Tiles per run: the most knots of any pixel in the image tile.
  const depth = new Uint32Array(nt * nt);
  for (let y = 0; y < n; y++)
    for (let x = 0; x < n; x++) {
      const t = Math.floor(y / tile) * nt + Math.floor(x / tile);
      depth[t] = Math.max(depth[t], s.index[2 * (y * n + x) + 1]);
    }
  const first = new Uint32Array(nt * nt);
  let total = 0;
  for (let t = 0; t < nt * nt; t++) {
    first[t] = total;
    total += depth[t];
  }
  const rows = Math.max(1, Math.ceil(total / tilesPerRow));
  const width = tilesPerRow * tile;
  const height = rows * tile;
  const atlas = new Float32Array(width * height * 2);
  const index = new Uint32Array(n * n * 2);
  for (let y = 0; y < n; y++)
    for (let x = 0; x < n; x++) {
      const p = y * n + x;
      const t = Math.floor(y / tile) * nt + Math.floor(x / tile);
      const o = s.index[2 * p];
      const c = s.index[2 * p + 1];
      index[2 * p] = first[t];
      index[2 * p + 1] = c;
      for (let j = 0; j < c; j++) {
        const a = first[t] + j;
        const ax = (a % tilesPerRow) * tile + (x % tile);
        const ay = Math.floor(a / tilesPerRow) * tile + (y % tile);
        atlas[2 * (ay * width + ax)] = s.knots[2 * (o + j)];
        atlas[2 * (ay * width + ax) + 1] = s.knots[2 * (o + j) + 1];
      }
    }
  return { tile, tilesPerRow, atlas, width, height, index, tiles: total };
}
