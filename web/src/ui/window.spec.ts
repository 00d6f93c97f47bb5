import { describe, expect, it } from "vitest";
import { evalTf } from "../tf/model";
import { autoThreshold, autoWindow, percentiles, viewValues, windowed, windowTf } from "./window";

describe("window / level", () => {
  it("is a grey ramp: 0 below the window, 1 above, linear between", () => {
    const w = { lo: 0.2, hi: 0.6 };
    const tf = windowTf(w);
    for (const s of [0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8, 1]) {
      const [r, g, b, a] = evalTf(tf.points, s);
      expect(a).toBeCloseTo(windowed(w, s), 6);
      expect([r, g, b]).toEqual([a, a, a].map((v) => expect.closeTo(v, 6)));
    }
    // Ends at the range's ends: no doubled points.
    expect(windowTf({ lo: 0, hi: 1 }).points).toEqual([[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]]);
  });
  it("takes percentiles from a histogram to within a bin", () => {
    const v = Float32Array.from({ length: 10001 }, (_, i) => i / 10000);
    const [p1, p50, p99] = percentiles(v, [1, 50, 99]);
    expect(Math.abs(p1 - 0.01)).toBeLessThan(1 / 2048);
    expect(Math.abs(p50 - 0.5)).toBeLessThan(1 / 2048);
    expect(Math.abs(p99 - 0.99)).toBeLessThan(1 / 2048);
  });
  it("reads ray maxima, minima or means over the pixels that meet the volume", () => {
    // Three pixels: (0.1, 0.5), empty (lo > hi), (0.2, 0.9).
    const mm = Float32Array.from([0.1, 0.5, 1, 0, 0.2, 0.9]);
    expect(Array.from(viewValues("mip", mm))).toEqual([0.5, 0.9].map(Math.fround));
    expect(Array.from(viewValues("minip", mm))).toEqual([0.1, 0.2].map(Math.fround));
    // Means from the splines: pixel 0 rises 0.1 → 0.5 over t 0..1 (mean 0.3); pixel 2 holds 0.2
    // for t 0..1 then rises to 0.9 at t 2 (mean (0.2 + 0.55) / 2).
    const splines = { n: 0, knots: Float32Array.from([0, 0.1, 1, 0.5, 0, 0.2, 1, 0.2, 2, 0.9]), index: Uint32Array.from([0, 2, 0, 0, 2, 3]) };
    const means = Array.from(viewValues("average", mm, splines));
    expect(means[0]).toBeCloseTo(0.3, 6);
    expect(means[1]).toBeCloseTo((0.2 + 0.55) / 2, 6);
  });
  it("spans the values from their 1st to 99.5th percentile, and says when they are flat", () => {
    const n = 1000;
    const mm = new Float32Array(2 * n);
    for (let i = 0; i < n; i++) [mm[2 * i], mm[2 * i + 1]] = [0, 0.2 + (0.5 * i) / n];
    const w = autoWindow("mip", mm);
    expect(w.flat).toBe(false);
    expect(w.lo).toBeGreaterThan(0.2);
    expect(w.lo).toBeLessThan(0.21);
    expect(w.hi).toBeGreaterThan(0.69);
    expect(w.hi).toBeLessThan(0.7);
    const flat = autoWindow("minip", mm);
    expect(flat.flat).toBe(true);
    expect(flat.hi).toBeGreaterThan(flat.lo);
    // lmip: the 25th percentile of the lit maxima under the window.
    const t = autoThreshold(mm, w);
    expect(t).toBeGreaterThan(0.2);
    expect(t).toBeLessThan(0.3);
  });
});
