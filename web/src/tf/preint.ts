// The 2D pre-integrated emission–absorption table (mirror of crates/pixelray-core/src/tf/preint.rs):
// for s_f, s_b on an m × m grid, premultiplied colour and optical depth of a segment of length l_ref,
// integrated with self-attenuation by midpoint substeps (at least one per grid cell of scalar change,
// optical depth ≤ 0.05 per substep at the TF's largest extinction).

const MAX_OPTICAL_DEPTH = 0.05;
const MAX_SUBSTEPS = 65536;

function sample(table: Float32Array, s: number, out: Float64Array): void {
  const f = Math.fround;
  const n = table.length / 4;
  const x = f(Math.min(Math.max(s, 0), 1) * f(n - 1));
  const i = Math.min(Math.floor(x), n - 2);
  const w = f(x - i);
  for (let c = 0; c < 4; c++) out[c] = f(table[i * 4 + c] + f(f(table[(i + 1) * 4 + c] - table[i * 4 + c]) * w));
}

/**
 * The opacity the range-max query (range_max.ts `queryRangeMax`, the Rust table's) finds on a
 * scalar range, as far as the pre-integration asks: whether it is zero, and its largest value.
 * That query's opacity is the largest of the table sampled at the range's ends and of the entries
 * strictly between; so the range is clear exactly where those samples are zero and no entry
 * between has opacity, which a prefix count of the entries with opacity answers at once. (An
 * arg-max grid over the table's n² entry pairs, built again on every TF edit, cost more than the
 * draft table itself during a TF drag.)
 */
export class OpacityRanges {
  private readonly n: number;
  /** Entries with opacity > 0 among the first i. */
  private readonly open: Uint32Array;
  constructor(private readonly table: Float32Array) {
    this.n = table.length / 4;
    this.open = new Uint32Array(this.n + 1);
    for (let i = 0; i < this.n; i++) this.open[i + 1] = this.open[i] + (table[i * 4 + 3] > 0 ? 1 : 0);
  }
  private readonly at = new Float64Array(4);
  /** The table's opacity sampled at `s` (as the query samples a range's ends). */
  private end(s: number): number {
    sample(this.table, s, this.at);
    return this.at[3];
  }
  /** Entries lo ..= hi strictly inside [s1, s2] (as the query takes them). */
  private inner(s1: number, s2: number): [number, number] {
    const f = Math.fround;
    const n1 = f(this.n - 1);
    return [Math.floor(f(Math.min(Math.max(s1, 0), 1) * n1)) + 1, Math.ceil(f(Math.min(Math.max(s2, 0), 1) * n1)) - 1];
  }
  /** No opacity on [s1, s2] (s1 ≤ s2). */
  clear(s1: number, s2: number): boolean {
    if (this.end(s1) > 0 || this.end(s2) > 0) return false;
    const [lo, hi] = this.inner(s1, s2);
    return lo > hi || this.open[hi + 1] === this.open[lo];
  }
  /** The largest opacity on [0, 1]. */
  max(): number {
    let best = Math.max(this.end(0), this.end(1));
    const [lo, hi] = this.inner(0, 1);
    for (let i = lo; i <= hi; i++) best = Math.max(best, this.table[i * 4 + 3]);
    return best;
  }
}

/** Premultiplied colour (r, g, b) and transmittance t of a run of substeps. */
type Piece = [number, number, number, number];
/** `f` in front of `b`. */
function over(f: Piece, b: Piece): Piece {
  return [f[0] + f[3] * b[0], f[1] + f[3] * b[1], f[2] + f[3] * b[2], f[3] * b[3]];
}

function write(out: Float32Array, e: number, p: Piece, clear: boolean): void {
  // A segment whose scalar range the TF leaves clear is exactly clear.
  if (clear) return;
  out[e * 4] = p[0];
  out[e * 4 + 1] = p[1];
  out[e * 4 + 2] = p[2];
  out[e * 4 + 3] = -Math.log(Math.max(p[3], 1e-30));
}

/**
 * RGBA32F m × m: (r, g, b) premultiplied and τ; row s_f, column s_b. As in the Rust table, every
 * entry takes r midpoint substeps per grid cell of scalar change (enough for the TF's largest
 * extinction), so the entries (i, i ± k) share the substeps of diagonal k and each is the
 * composite of a window of them, read from per-block suffix and prefix composites.
 */
export function preintegrate(table: Float32Array, density: number, m: number, lRef: number): Float32Array {
  const out = new Float32Array(m * m * 4);
  const op = new OpacityRanges(table);
  const kappa = density * op.max();
  if (!(lRef > 0 && kappa > 0)) return out;
  const v = new Float64Array(4);
  const m1 = m - 1;
  const g = (i: number) => Math.fround(Math.fround(i) / Math.fround(m1));
  const clear = (i: number, j: number) => op.clear(g(i), g(j));
  const piece = (s: number, dl: number): Piece => {
    sample(table, s, v);
    const a = -Math.expm1(-v[3] * density * dl);
    return [v[0] * a, v[1] * a, v[2] * a, 1 - a];
  };
  for (let i = 0; i < m; i++) write(out, i * m + i, piece(g(i), lRef), clear(i, i));
  for (let k = 1; k < m; k++) {
    const r = Math.min(Math.max(Math.ceil((kappa * lRef) / (MAX_OPTICAL_DEPTH * k)), 1), Math.max(Math.floor(MAX_SUBSTEPS / k), 1));
    const gLen = m1 * r;
    const dl = lRef / (k * r);
    const x: Piece[] = new Array(gLen);
    for (let g = 0; g < gLen; g++) x[g] = piece(Math.fround((g + 0.5) / gLen), dl);
    const w = k * r;
    const suf: Piece[] = new Array(gLen), rsuf: Piece[] = new Array(gLen);
    const pre: Piece[] = new Array(gLen), rpre: Piece[] = new Array(gLen);
    for (let g = gLen - 1; g >= 0; g--) {
      const end = (g + 1) % w === 0 || g + 1 === gLen;
      suf[g] = end ? x[g] : over(x[g], suf[g + 1]);
      rsuf[g] = end ? x[g] : over(rsuf[g + 1], x[g]);
    }
    for (let g = 0; g < gLen; g++) {
      const start = g % w === 0;
      pre[g] = start ? x[g] : over(pre[g - 1], x[g]);
      rpre[g] = start ? x[g] : over(x[g], rpre[g - 1]);
    }
    for (let i = 0; i + k < m; i++) {
      const a = i * r, b = a + w - 1;
      const aligned = a % w === 0;
      const c = clear(i, i + k);
      write(out, i * m + i + k, aligned ? suf[a] : over(suf[a], pre[b]), c);
      write(out, (i + k) * m + i, aligned ? rsuf[a] : over(rpre[b], rsuf[a]), c);
    }
  }
  return out;
}
