// The n × n arg-max grid a GPU samples (mirror of crates/pixelray-core/src/tf/range_max/grid2d.rs):
// grid[i·n + j] (i ≤ j) is the entry of largest key on entries [i, j], ties by the rule. Key = opacity
// (or its negation for MinIP). Sub-range edits update it incrementally (seed §7.2.3).
import type { TieRule } from "./model";

export function wins(cand: number, best: number, tie: TieRule): boolean {
  return tie === "smaller" ? cand > best : cand >= best;
}

export function keysOf(table: Float32Array, negate: boolean): Float32Array {
  const n = table.length / 4;
  const k = new Float32Array(n);
  for (let i = 0; i < n; i++) k[i] = negate ? -table[i * 4 + 3] : table[i * 4 + 3];
  return k;
}

export class ArgMaxGrid {
  readonly n: number;
  readonly arg: Uint16Array;
  constructor(
    public key: Float32Array,
    readonly tie: TieRule,
  ) {
    this.n = key.length;
    if (this.n > 4096) throw new Error(`an arg-max grid over ${this.n} entries is too large for a texture`);
    this.arg = new Uint16Array(this.n * this.n);
    for (let i = 0; i < this.n; i++) this.row(i, i, null);
  }
  private row(i: number, j0: number, edited: [number, number] | null): void {
    const n = this.n;
    const a = this.arg;
    const k = this.key;
    const base = i * n;
    let j = j0;
    if (j === i) {
      a[base + i] = i;
      j++;
    }
    for (; j < n; j++) {
      const prev = a[base + j - 1];
      const v = wins(k[j], k[prev], this.tie) ? j : prev;
      if (edited && j > edited[1] && a[base + j] === v && (v < edited[0] || v > edited[1])) return;
      a[base + j] = v;
    }
  }
  /** Keys changed on entries [lo, hi]: bring the grid up to date. */
  update(key: Float32Array, lo: number, hi: number): void {
    this.key = key;
    for (let i = 0; i <= hi; i++) this.row(i, Math.max(i, lo), [lo, hi]);
  }
  argmax(i: number, j: number): number {
    return this.arg[i * this.n + j];
  }
}

/** The range-max query of crates/pixelray-core/src/tf/range_max/mod.rs (reference for the shader). */
export function queryRangeMax(table: Float32Array, grid: ArgMaxGrid, s1: number, s2: number, negate: boolean): [number, number, number, number] {
  const f = Math.fround;
  if (s1 > s2) [s1, s2] = [s2, s1];
  const n = table.length / 4;
  const n1 = f(n - 1);
  const sample = (s: number): [number, number, number, number] => {
    const x = f(Math.min(Math.max(s, 0), 1) * n1);
    const i = Math.min(Math.floor(x), n - 2);
    const w = f(x - i);
    const o: [number, number, number, number] = [0, 0, 0, 0];
    for (let c = 0; c < 4; c++) o[c] = f(table[i * 4 + c] + f(f(table[(i + 1) * 4 + c] - table[i * 4 + c]) * w));
    return o;
  };
  const key = (c: number[]) => (negate ? -c[3] : c[3]);
  let best = sample(s1);
  const b = sample(s2);
  const lo = Math.floor(f(Math.min(Math.max(s1, 0), 1) * n1)) + 1;
  const hi = Math.ceil(f(Math.min(Math.max(s2, 0), 1) * n1)) - 1;
  if (lo <= hi) {
    const e = grid.argmax(lo, hi);
    const c: [number, number, number, number] = [table[e * 4], table[e * 4 + 1], table[e * 4 + 2], table[e * 4 + 3]];
    if (wins(key(c), key(best), grid.tie)) best = c;
  }
  if (wins(key(b), key(best), grid.tie)) best = b;
  return best;
}
