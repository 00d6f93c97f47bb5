// One layered MM slab (lsi.rs `compute_mm_slabs`): the (min, max) of the pixel's spline inside slab
// u_j of the u_k slabs bounded by u_edges, clamped into the exact MM-PRI range, with the slabs that
// hold the spline's extremes stretched to the exact extremes (`widen_to`). Empty: (1e30, -1e30).
uniform float u_edges[65];
uniform int u_k;
uniform int u_j;
uniform highp sampler2D u_knots;
uniform highp usampler2D u_index;
uniform highp sampler2D u_mm;
in vec2 v_uv;
out vec4 o_color;

#ifdef TILED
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

// lsi.rs `slab_of`: the slab of t (an edge belongs to the slab above it; the last is closed).
int slab_of(float t) {
  int j = 0;
  for (int i = 1; i < 64; i++) {
    if (i >= u_k) break;
    if (u_edges[i] <= t) j = i;
  }
  return j;
}
float lerp_at(vec2 a, vec2 b, float t) { return b.x > a.x ? a.y + (b.y - a.y) * ((t - a.x) / (b.x - a.x)) : a.y; }

// Slab ranges in slab order: feed pieces; `done(j, lo, hi)` is called per finished slab.
vec2 g_this;      // slab u_j's range
int g_cur;
vec2 g_range;
float g_tlo;      // targets for the slabs that get the exact extremes
float g_thi;
int g_jlo;
int g_jhi;
void close_slab() {
  if (g_cur < 0) return;
  vec2 r = g_range;
  if (g_cur == u_j) g_this = r;
  if (g_jlo < 0 && r.x <= g_tlo) g_jlo = g_cur;
  if (g_jhi < 0 && r.y >= g_thi) g_jhi = g_cur;
}
void piece(int j, float a, float b) {
  if (j != g_cur) { close_slab(); g_cur = j; g_range = vec2(1e30, -1e30); }
  g_range = vec2(min(g_range.x, min(a, b)), max(g_range.y, max(a, b)));
}

void main() {
  ivec2 size = textureSize(u_index, 0);
  ivec2 p = ivec2(v_uv * vec2(size));
#ifdef TILED
  g_local = p % u_tile;
#endif
  uvec2 ix = texelFetch(u_index, p, 0).rg;
  vec2 ex = texelFetch(u_mm, p, 0).rg;
  bool exact = ex.x <= ex.y;
  // The spline's own extremes, then the clamped targets.
  float L = 1e30;
  float H = -1e30;
  for (uint j = 0u; j < ix.y; j++) { float s = knot_of(ix, j).y; L = min(L, s); H = max(H, s); }
  g_tlo = exact ? (L <= ex.y ? max(L, ex.x) : 1e30) : -1e30;
  g_thi = exact ? (H >= ex.x ? min(H, ex.y) : -1e30) : 1e30;
  g_this = vec2(1e30, -1e30);
  g_cur = -1;
  g_jlo = -1;
  g_jhi = -1;
  if (ix.y == 1u) {
    vec2 k0 = knot_of(ix, 0u);
    piece(slab_of(k0.x), k0.y, k0.y);
  }
  vec2 prev = ix.y > 0u ? knot_of(ix, 0u) : vec2(0.0);
  for (uint j = 1u; j < ix.y; j++) {
    vec2 k = knot_of(ix, j);
    if (k.x > prev.x) {
      int ja = slab_of(prev.x);
      int jb = slab_of(k.x);
      float start = prev.y;
      for (int i = ja; i < jb; i++) {
        float e = lerp_at(prev, k, u_edges[i + 1]);
        piece(i, start, e);
        start = e;
      }
      piece(jb, start, k.y);
    }
    prev = k;
  }
  close_slab();
  vec2 r = g_this;
  if (exact && r.x <= r.y) {
    r = clamp(r, ex.x, ex.y);
    if (g_jlo == u_j) r.x = ex.x;
    if (g_jhi == u_j) r.y = ex.y;
  }
  o_color = vec4(r, 0.0, 1.0);
}
