import { describe, expect, it } from "vitest";
import { ArgMaxGrid, keysOf, queryRangeMax, wins } from "./range_max";
import { tfTable, type TfPoint } from "./model";

function rng(seed: number) {
  let x = seed;
  return () => ((x = (x * 1103515245 + 12345) & 0x7fffffff) / 0x7fffffff);
}

function randomTable(r: () => number, n: number): Float32Array {
  const k = 2 + Math.floor(r() * 8);
  const pts: TfPoint[] = Array.from({ length: k }, (_, i) => [i / (k - 1), r(), r(), r(), Math.floor(r() * 4) / 4]);
  return tfTable({ name: "t", points: pts, density_scale: 1, table_size: n, tie: "smaller" }, n);
}

describe("arg-max grid", () => {
  it("matches brute force with both tie rules and after incremental updates", () => {
    const r = rng(7);
    for (let c = 0; c < 30; c++) {
      const n = 2 + Math.floor(r() * 120);
      const t = randomTable(r, n);
      for (const tie of ["smaller", "larger"] as const) {
        const g = new ArgMaxGrid(keysOf(t, false), tie);
        const brute = (key: Float32Array, i: number, j: number) => {
          let b = i;
          for (let e = i + 1; e <= j; e++) if (wins(key[e], key[b], tie)) b = e;
          return b;
        };
        for (let q = 0; q < 50; q++) {
          const i = Math.floor(r() * n);
          const j = i + Math.floor(r() * (n - i));
          expect(g.argmax(i, j)).toBe(brute(g.key, i, j));
        }
        // Edit a sub-range, update in place, compare with a rebuild.
        const other = randomTable(r, n);
        const lo = Math.floor(r() * n);
        const hi = lo + Math.floor(r() * (n - lo));
        const edited = t.slice();
        edited.set(other.subarray(lo * 4, (hi + 1) * 4), lo * 4);
        g.update(keysOf(edited, false), lo, hi);
        const full = new ArgMaxGrid(keysOf(edited, false), tie);
        expect(Array.from(g.arg)).toEqual(Array.from(full.arg));
      }
    }
  });
  it("answers range-max queries as a dense scan of the piecewise-linear table bounds them", () => {
    const r = rng(3);
    const t = randomTable(r, 64);
    const g = new ArgMaxGrid(keysOf(t, false), "smaller");
    for (let q = 0; q < 200; q++) {
      const a = r();
      const b = r();
      const best = queryRangeMax(t, g, Math.min(a, b), Math.max(a, b), false)[3];
      for (let k = 0; k <= 50; k++) {
        const s = Math.min(a, b) + (Math.abs(b - a) * k) / 50;
        const x = s * 63;
        const i = Math.min(Math.floor(x), 62);
        const v = t[i * 4 + 3] + (t[(i + 1) * 4 + 3] - t[i * 4 + 3]) * (x - i);
        expect(v).toBeLessThanOrEqual(best + 1e-6);
      }
    }
  });
});
