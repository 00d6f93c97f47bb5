// The spline-mode loop (mirror of `run` in crates/pixelray-core/src/render/mod.rs): each pixel's knots
// front to back from the compact 2D knot texture + index texture (seed §8.4.2), or with TILED from
// the tiled 2D texture stack (§8.4.1). Each mode file defines
// the hooks `void begin(vec2 mm, vec2 first, uint count)` (or, with NEEDS_RANGE, `begin_range` that
// also gets the spline's scalar range from a first pass), `bool segment(vec2 a, vec2 b)` (false
// stops) and `vec4 finish()`, holding its state in globals. With SLAB only the ray part inside one
// depth slab is fed (a layered slab image, renderers/lsi.ts).
uniform highp sampler2D u_knots;   // RG32F, (t, s), KNOT_TEX_WIDTH wide
uniform highp usampler2D u_index;  // RG32UI, N × N: first knot, count
uniform highp sampler2D u_mm;      // RG32F: (min, max) per pixel
in vec2 v_uv;
out vec4 o_color;
#ifdef SLAB
uniform vec2 u_slab;               // the slab's [t0, t1)
#endif

#ifdef TILED
// The tiled 2D texture stack (seed §8.4.1): knot j of pixel p is at p's place in atlas tile (first + j).
uniform int u_tile;
uniform int u_tiles_per_row;
ivec2 g_local;
vec2 knot_of(uvec2 ix, uint j) {
  int a = int(ix.x + j);
  ivec2 at = ivec2(a % u_tiles_per_row, a / u_tiles_per_row) * u_tile + g_local;
  return texelFetch(u_knots, at, 0).rg;
}
#else
const int KNOT_W = 4096;
vec2 knot_of(uvec2 ix, uint j) {
  uint k = ix.x + j;
  return texelFetch(u_knots, ivec2(int(k % uint(KNOT_W)), int(k / uint(KNOT_W))), 0).rg;
}
#endif

void main() {
  ivec2 size = textureSize(u_index, 0);
  ivec2 p = ivec2(v_uv * vec2(size));
  uvec2 ix = texelFetch(u_index, p, 0).rg;
  vec2 mm = texelFetch(u_mm, p, 0).rg;
#ifdef TILED
  g_local = p % u_tile;
#endif
  if (ix.y == 0u && !(mm.x <= mm.y)) { o_color = vec4(0.0); return; }
  vec2 prev = ix.y > 0u ? knot_of(ix, 0u) : vec2(0.0);
#ifdef NEEDS_RANGE
  float lo = 1e30;
  float hi = -1e30;
  for (uint j = 0u; j < ix.y; j++) { float s = knot_of(ix, j).y; lo = min(lo, s); hi = max(hi, s); }
  begin_range(mm, prev, ix.y, lo, hi);
#else
  begin(mm, prev, ix.y);
#endif
  for (uint j = 1u; j < ix.y; j++) {
    vec2 k = knot_of(ix, j);
#ifdef SLAB
    // One layered slab image (lsi.rs `for_each_piece`): the segment's part inside [t0, t1).
    if (k.x > prev.x) {
      float a = max(prev.x, u_slab.x);
      float b = min(k.x, u_slab.y);
      if (b > a) {
        float inv = 1.0 / (k.x - prev.x);
        if (!segment(vec2(a, prev.y + (k.y - prev.y) * ((a - prev.x) * inv)), vec2(b, prev.y + (k.y - prev.y) * ((b - prev.x) * inv)))) break;
      }
      if (k.x >= u_slab.y) break;
    }
#else
    if (!segment(prev, k)) break;
#endif
    prev = k;
  }
  o_color = finish();
}
