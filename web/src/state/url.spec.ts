import { describe, expect, it } from "vitest";
import { decodeState, encodeState, DEFAULT_STATE } from "./url";

describe("URL state", () => {
  it("round-trips every field", () => {
    const s = { dataset: "ct", mode: "mop", dir: [0.6, 0, 0.8] as [number, number, number], tf: "custom", points: [[0, 0, 0, 0, 0], [1, 1, 0.5, 0.25, 0.9]], density: 0.3, tie: "larger" as const, depth: "ramp", dparams: [0.9, 0.1], thr: 0.25, layout: "tiled" as const };
    expect(decodeState(encodeState(s))).toEqual(s);
  });
  it("falls back to defaults on garbage and normalises the direction", () => {
    expect(decodeState("#dir=a,b&tie=sideways&points=1,2")).toEqual({ ...DEFAULT_STATE });
    expect(decodeState("#dir=0,0,2").dir).toEqual([0, 0, 1]);
  });
});
