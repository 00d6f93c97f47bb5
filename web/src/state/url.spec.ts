import { describe, expect, it } from "vitest";
import { decodeState, encodeState, DEFAULT_STATE } from "./url";

describe("URL state", () => {
  it("round-trips every field", () => {
    const s = { dataset: "ct", mode: "mop", dir: [0.6, 0, 0.8] as [number, number, number], tf: "custom", points: [[0, 0, 0, 0, 0], [1, 1, 0.5, 0.25, 0.9]], density: 0.3, tie: "larger" as const, depth: "ramp", dparams: [0.9, 0.1], thr: 0.25, thrAuto: false, intensity: "tf" as const, win: [0.125, 0.75] as [number, number], winAuto: false, layout: "tiled" as const, zoom: 2.5, at: [0.25, 0.6] as [number, number] };
    expect(decodeState(encodeState(s))).toEqual(s);
    const auto = { ...s, thrAuto: true, intensity: "window" as const, winAuto: true };
    expect(decodeState(encodeState(auto))).toEqual(auto);
  });
  it("refuses a window that is not inside [0, 1] with its ends in order", () => {
    for (const w of ["0.5,0.2", "-0.1,0.5", "0.2,1.5", "a,b", "0.3"]) expect(decodeState(`#win=${w}`).win).toBeUndefined();
    expect(decodeState("#win=0.2,0.6").win).toEqual([0.2, 0.6]);
    expect(decodeState("#win=0.2,0.6").winAuto).toBe(false);
  });
  it("falls back to defaults on garbage and normalises the direction", () => {
    expect(decodeState("#dir=a,b&tie=sideways&points=1,2")).toEqual({ ...DEFAULT_STATE });
    expect(decodeState("#dir=0,0,2").dir).toEqual([0, 0, 1]);
  });
});
