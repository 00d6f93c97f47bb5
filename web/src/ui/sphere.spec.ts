import { describe, expect, it } from "vitest";
import { blendWeights, nearestSamples, type V3 } from "./sphere";
// The Rust reference's choice of samples and blend weights (lsi::nearest_samples, lsi::blend_weights),
// written by `make goldens`.
import choice from "../../../testdata/render/offsample/choice.json";

const golden = choice as unknown as {
  dirs: V3[];
  queries: { direction: V3; k: number; near: [number, number][]; weights: number[] }[];
};

describe("the samples of a view between them (mirror of lsi.rs)", () => {
  it("are the Rust reference's, nearest first, with its blend weights", () => {
    const views = golden.dirs.map((direction, id) => ({ id, direction }));
    for (const q of golden.queries) {
      const got = nearestSamples(q.direction, views, q.k);
      expect(got.length).toBe(q.near.length);
      got.forEach((g, j) => expect(g.angleDeg).toBeCloseTo(q.near[j][1], 9));
      // Samples at one angle (to rounding) may come in either order; the others in the reference's.
      const key = (id: number, a: number) => `${a.toFixed(9)}:${id}`;
      expect(got.map((g) => key(g.view.id, g.angleDeg)).sort()).toEqual(q.near.map(([id, a]) => key(id, a)).sort());
      const w = blendWeights(got.map((g) => g.angleDeg));
      w.forEach((x, j) => expect(x).toBeCloseTo(q.weights[j], 9));
    }
    expect(golden.queries.some((q) => q.weights[0] === 1)).toBe(true);
    expect(golden.queries.some((q) => q.weights.every((w) => w > 0 && w < 1))).toBe(true);
  });

  it("share the weight among samples the view sits on", () => {
    expect(blendWeights([2, 0, 5e-7])).toEqual([0, 0.5, 0.5]);
    expect(blendWeights([1, 3]).map((x) => +x.toFixed(12))).toEqual([0.75, 0.25]);
  });
});
