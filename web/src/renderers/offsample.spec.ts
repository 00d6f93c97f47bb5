import { describe, expect, it } from "vitest";
import { camera, slabEdges, MAX_SLABS } from "./lsi";
import { axisFor, decodeAxis, planeAxes } from "./ortho3";
import { dot } from "../ui/sphere";

describe("views between the samples (mirrors of lsi.rs and ortho3.rs)", () => {
  it("slab edges span the box's depth range in equal slabs", () => {
    const box = { dims: [10, 20, 5], spacing: [1, 0.5, 2] };
    for (const d of [[0, 0, 1], [0.3, -0.8, 0.5], [-1, 0, 0]] as [number, number, number][]) {
      const cam = camera(d, [0, 0, 1].map((v, i) => v + (i === 0 ? 0.1 : 0)) as [number, number, number]);
      const e = slabEdges(box, cam.direction, 7);
      expect(e.length).toBe(8);
      const w = e[1] - e[0];
      for (let j = 1; j < 8; j++) expect(e[j] - e[j - 1]).toBeCloseTo(w, 4);
      // The box's corners lie inside [e0, e7], the nearest and farthest on its ends.
      const ext = [9, 9.5, 8];
      const c = ext.map((x) => x / 2);
      const r = Math.hypot(...ext) / 2;
      const ts = [...Array(8).keys()].map((i) => dot([0, 1, 2].map((a) => ((i >> a) & 1 ? ext[a] : 0) - c[a]) as [number, number, number], cam.direction) + r);
      expect(Math.min(...ts)).toBeCloseTo(e[0], 4);
      expect(Math.max(...ts)).toBeCloseTo(e[7], 4);
    }
    expect(() => slabEdges(box, [0, 0, 1], 0)).toThrow();
    expect(() => slabEdges(box, [0, 0, 1], MAX_SLABS + 1)).toThrow();
  });
  it("a camera is orthonormal with right = direction × up", () => {
    const c = camera([0.2, 0.9, -0.3], [0, 0, 1]);
    expect(dot(c.direction, c.up)).toBeCloseTo(0, 12);
    expect(dot(c.right, c.up)).toBeCloseTo(0, 12);
    expect(dot(c.right, c.right)).toBeCloseTo(1, 12);
  });
  it("the axis closest to a direction, ties to the lower axis", () => {
    expect(axisFor([0.9, 0.1, -0.2])).toBe(0);
    expect(axisFor([0.1, -0.9, 0.2])).toBe(1);
    expect(axisFor([0.5, 0.5, 0.5])).toBe(0);
    expect(axisFor([0, -0.5, 0.5])).toBe(1);
    expect(planeAxes(0)).toEqual([1, 2]);
    expect(planeAxes(2)).toEqual([0, 1]);
  });
  it("decodes delta-coded voxel indices per pixel", () => {
    // Two pixels: knots at voxels 0, 2, 5 and 1, 4.
    const a = decodeAxis(2, 1, 2, [3, 2], [0, 2, 3, 1, 3], [0, 255, 128, 10, 20], 2.5, 1 / 255);
    expect(Array.from(a.index)).toEqual([0, 3, 3, 2]);
    expect(Array.from(a.knots.filter((_, i) => i % 2 === 0))).toEqual([0, 5, 12.5, 2.5, 10]);
    expect(a.knots[3]).toBeCloseTo(1, 6);
  });
});
