import { describe, expect, it } from "vitest";
import { ArgMaxGrid, keysOf, queryRangeMax } from "./range_max";
import { tfTable, type TfPoint } from "./model";
import { OpacityRanges } from "./preint";

function rng(seed: number) {
  let x = seed;
  return () => ((x = (x * 1103515245 + 12345) & 0x7fffffff) / 0x7fffffff);
}

describe("the pre-integration's opacity ranges", () => {
  it("say clear exactly where the range-max query finds no opacity, and its largest opacity", () => {
    const r = rng(11);
    let clear = 0;
    let open = 0;
    for (let c = 0; c < 40; c++) {
      const n = 2 + Math.floor(r() * 300);
      // Points with opacity 0 in runs (clear ranges), some tiny (a query must still see them).
      const k = 2 + Math.floor(r() * 8);
      const pts: TfPoint[] = Array.from({ length: k }, (_, i) => [i / (k - 1), r(), r(), r(), r() < 0.5 ? 0 : r() < 0.2 ? 1e-7 : r()]);
      const table = tfTable({ name: "t", points: pts, density_scale: 1, table_size: n, tie: "smaller" }, n);
      const grid = new ArgMaxGrid(keysOf(table, false), "smaller");
      const op = new OpacityRanges(table);
      expect(op.max()).toBe(queryRangeMax(table, grid, 0, 1, false)[3]);
      for (let q = 0; q < 200; q++) {
        // Ends on the entries, between them, on a grid of levels and outside [0, 1].
        const pick = () => (r() < 0.3 ? Math.floor(r() * n) / (n - 1) : r() < 0.1 ? r() * 1.4 - 0.2 : Math.fround(Math.floor(r() * 64) / 63));
        let [a, b] = [pick(), pick()];
        if (a > b) [a, b] = [b, a];
        const want = !(queryRangeMax(table, grid, a, b, false)[3] > 0);
        expect(op.clear(a, b)).toBe(want);
        if (want) clear++;
        else open++;
      }
    }
    // Both answers were asked about often.
    expect(clear).toBeGreaterThan(500);
    expect(open).toBeGreaterThan(500);
  });
});
