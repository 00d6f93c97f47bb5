// The 2D pre-integrated emission–absorption table (mirror of crates/pixelray-core/src/tf/preint.rs):
// for s_f, s_b on an m × m grid, premultiplied colour and optical depth of a segment of length l_ref,
// integrated with self-attenuation by midpoint substeps (one per grid cell of scalar change, optical
// depth ≤ 0.05 per substep).
import { ArgMaxGrid, queryRangeMax } from "./range_max";

const MAX_OPTICAL_DEPTH = 0.05;
const MAX_SUBSTEPS = 65536;

function sample(table: Float32Array, s: number, out: Float64Array): void {
  const f = Math.fround;
  const n = table.length / 4;
  const x = f(Math.min(Math.max(s, 0), 1) * f(n - 1));
  const i = Math.min(Math.floor(x), n - 2);
  const w = f(x - i);
  for (let c = 0; c < 4; c++) out[c] = f(table[i * 4 + c] + f(f(table[(i + 1) * 4 + c] - table[i * 4 + c]) * w));
}

/** RGBA32F m × m: (r, g, b) premultiplied and τ; row s_f, column s_b. */
export function preintegrate(table: Float32Array, grid: ArgMaxGrid, density: number, m: number, lRef: number): Float32Array {
  const out = new Float32Array(m * m * 4);
  const v = new Float64Array(4);
  const g = (i: number) => Math.fround(Math.fround(i) / Math.fround(m - 1));
  for (let i = 0; i < m; i++) {
    for (let j = 0; j < m; j++) {
      const sf = g(i);
      const sb = g(j);
      const kmax = density * queryRangeMax(table, grid, sf, sb, false)[3];
      let r = 0, gg = 0, b = 0, tr = 1;
      if (lRef > 0 && kmax > 0) {
        const ds = sb - sf;
        const n = Math.min(Math.max(Math.max(Math.ceil(Math.abs(ds) * (m - 1)), Math.ceil((kmax * lRef) / MAX_OPTICAL_DEPTH)), 1), MAX_SUBSTEPS);
        const dl = lRef / n;
        for (let k = 0; k < n; k++) {
          const s = sf + ds * ((k + 0.5) / n);
          sample(table, Math.fround(s), v);
          const alpha = 1 - Math.exp(-v[3] * density * dl);
          const wgt = tr * alpha;
          r += wgt * v[0];
          gg += wgt * v[1];
          b += wgt * v[2];
          tr *= 1 - alpha;
        }
      }
      const e = (i * m + j) * 4;
      out[e] = r;
      out[e + 1] = gg;
      out[e + 2] = b;
      out[e + 3] = -Math.log(Math.max(tr, 1e-30));
    }
  }
  return out;
}
