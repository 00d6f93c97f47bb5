// Depth functions (mirror of crates/pixelray-core/src/render/depth.rs): JSON kinds ramp, exponential,
// spline over normalised depth; the renderers use them as linear splines (an exponential as 64 pieces).
import { RENDER_DEFAULTS } from "../registry";

export type DepthFunction = { kind: "ramp"; near: number; far: number } | { kind: "exponential"; density: number } | { kind: "spline"; points: [number, number][] };

export const EXP_PIECES = 64;
export const DEPTH_PRESETS: Record<string, DepthFunction> = {
  // The renderer's default depth function (the registry's).
  ramp: { kind: "ramp", near: RENDER_DEFAULTS.depth_params[0], far: RENDER_DEFAULTS.depth_params[1] },
  exponential: { kind: "exponential", density: 2.0 },
};

export function depthPoints(d: DepthFunction): [number, number][] {
  const f = Math.fround;
  if (d.kind === "ramp") return [[0, d.near], [1, d.far]];
  if (d.kind === "exponential")
    return Array.from({ length: EXP_PIECES + 1 }, (_, i) => {
      const u = f(f(i) / f(EXP_PIECES));
      return [u, f(Math.exp(f(-f(d.density) * u)))] as [number, number];
    });
  return d.points;
}

export function isDecreasing(p: [number, number][]): boolean {
  return p.every((q, i) => i === 0 || q[1] <= p[i - 1][1]);
}

/** From the render settings' (kind, params) form (testdata case.json, the bindings). */
export function depthFrom(kind: string, params: number[]): DepthFunction {
  if (kind === "ramp") return { kind, near: params[0], far: params[1] };
  if (kind === "exponential") return { kind, density: params[0] };
  const pts: [number, number][] = [];
  for (let i = 0; i + 1 < params.length; i += 2) pts.push([params[i], params[i + 1]]);
  return { kind: "spline", points: pts };
}
