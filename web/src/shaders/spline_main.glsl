// The spline-mode loop (mirror of `run` in crates/pixelray-core/src/render/mod.rs): each pixel's knots
// front to back from the compact 2D knot texture + index texture (seed §8.4.2). Each mode file defines
// the hooks `void begin(vec2 mm, vec2 first, uint count)` (or, with NEEDS_RANGE, `begin_range` that
// also gets the spline's scalar range from a first pass), `bool segment(vec2 a, vec2 b)` (false
// stops) and `vec4 finish()`, holding its state in globals.
uniform highp sampler2D u_knots;   // RG32F, (t, s), KNOT_TEX_WIDTH wide
uniform highp usampler2D u_index;  // RG32UI, N × N: first knot, count
uniform highp sampler2D u_mm;      // RG32F: (min, max) per pixel
in vec2 v_uv;
out vec4 o_color;

const int KNOT_W = 4096;
vec2 knot(uint k) { return texelFetch(u_knots, ivec2(int(k % uint(KNOT_W)), int(k / uint(KNOT_W))), 0).rg; }

void main() {
  ivec2 size = textureSize(u_index, 0);
  ivec2 p = ivec2(v_uv * vec2(size));
  uvec2 ix = texelFetch(u_index, p, 0).rg;
  vec2 mm = texelFetch(u_mm, p, 0).rg;
  if (ix.y == 0u && !(mm.x <= mm.y)) { o_color = vec4(0.0); return; }
  vec2 prev = ix.y > 0u ? knot(ix.x) : vec2(0.0);
#ifdef NEEDS_RANGE
  float lo = 1e30;
  float hi = -1e30;
  for (uint j = 0u; j < ix.y; j++) { float s = knot(ix.x + j).y; lo = min(lo, s); hi = max(hi, s); }
  begin_range(mm, prev, ix.y, lo, hi);
#else
  begin(mm, prev, ix.y);
#endif
  for (uint j = 1u; j < ix.y; j++) {
    vec2 k = knot(ix.x + j);
    if (!segment(prev, k)) break;
    prev = k;
  }
  o_color = finish();
}
