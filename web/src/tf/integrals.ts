// Running integrals of TF channels (mirror of tf/preint.rs `IntegralTable`), as RGBA32F textures.
export type Channels = (rgba: Float32Array, i: number, density: number) => [number, number, number, number];

export const GLOW: Channels = (t, i, d) => [t[i * 4] * t[i * 4 + 3] * d, t[i * 4 + 1] * t[i * 4 + 3] * d, t[i * 4 + 2] * t[i * 4 + 3] * d, 0];
export const EXTINCTION: Channels = (t, i, d) => [t[i * 4 + 3] * d, 0, 0, 0];
export const OPACITY: Channels = (t, i) => [t[i * 4 + 3], 0, 0, 0];

export function integralTables(table: Float32Array, density: number, f: Channels): { val: Float32Array; cum: Float32Array } {
  const n = table.length / 4;
  const h = 1 / (n - 1);
  const val = new Float64Array(n * 4);
  for (let i = 0; i < n; i++) val.set(f(table, i, density), i * 4);
  const cum = new Float64Array(n * 4);
  for (let i = 1; i < n; i++) for (let c = 0; c < 4; c++) cum[i * 4 + c] = cum[(i - 1) * 4 + c] + 0.5 * h * (val[(i - 1) * 4 + c] + val[i * 4 + c]);
  return { val: Float32Array.from(val), cum: Float32Array.from(cum) };
}
