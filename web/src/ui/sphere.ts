// View directions: nearest sample, the camera basis, rotations (the mirror of geom/camera.rs's default up).
export type V3 = [number, number, number];

export const dot = (a: V3, b: V3) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
export const cross = (a: V3, b: V3): V3 => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
export const norm = (a: V3): V3 => {
  const n = Math.hypot(a[0], a[1], a[2]);
  return [a[0] / n, a[1] / n, a[2] / n];
};

/** +z, or +y when the direction is near ±z (as the core's default_up). */
export function defaultUp(d: V3): V3 {
  const z: V3 = Math.abs(d[2]) > 0.99 ? [0, 1, 0] : [0, 0, 1];
  return norm(cross(cross(d, z), d));
}

/** Rotate `v` about unit `axis` by `a` radians (Rodrigues). */
export function rotate(v: V3, axis: V3, a: number): V3 {
  const c = Math.cos(a);
  const s = Math.sin(a);
  const k = cross(axis, v);
  const d = dot(axis, v) * (1 - c);
  return norm([v[0] * c + k[0] * s + axis[0] * d, v[1] * c + k[1] * s + axis[1] * d, v[2] * c + k[2] * s + axis[2] * d]);
}

/** A trackball step: screen drag (dx right, dy down, radians) turns the direction about the view's up and right. */
export function drag(dir: V3, up: V3, dx: number, dy: number): V3 {
  const right = norm(cross(dir, up));
  let d = rotate(dir, up, -dx);
  d = rotate(d, right, dy);
  return d;
}

/** lsi::nearest_samples: the `k` views closest in angle to `dir`, nearest first (equal angles in
 *  the order given), with their angles in degrees (testdata/offsample_choice.json holds both to it). */
export function nearestSamples<T extends { id: number; direction: V3 }>(dir: V3, views: readonly T[], k: number): { view: T; angleDeg: number }[] {
  return views
    .map((view, i) => ({ view, i, angleDeg: (Math.acos(Math.min(1, Math.max(-1, dot(dir, view.direction)))) * 180) / Math.PI }))
    .sort((a, b) => a.angleDeg - b.angleDeg || a.i - b.i)
    .slice(0, k)
    .map(({ view, angleDeg }) => ({ view, angleDeg }));
}

/** lsi::blend_weights: inverse angle, normalised; samples the view sits on share all the weight. */
export function blendWeights(anglesDeg: readonly number[]): number[] {
  const on = anglesDeg.filter((a) => a < 1e-6).length;
  if (on > 0) return anglesDeg.map((a) => (a < 1e-6 ? 1 / on : 0));
  const w = anglesDeg.map((a) => 1 / a);
  const sum = w.reduce((x, y) => x + y, 0);
  return w.map((x) => x / sum);
}

/** The view closest in angle to `dir` ([`nearestSamples`] with k = 1). */
export function nearest(dir: V3, views: { id: number; direction: V3 }[]): { id: number; angleDeg: number } {
  const [n] = nearestSamples(dir, views, 1);
  return { id: n.view.id, angleDeg: n.angleDeg };
}
