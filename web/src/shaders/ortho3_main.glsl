// Any view from the three orthogonal LS-PRIs (ortho3.rs): the target pixel's ray, clipped to the
// volume box, is sampled at its ends and where it crosses the data slices (SLICE_AXIS: planes
// perpendicular to the closest volume axis every u_h world units along it; otherwise planes
// perpendicular to the view every u_h along the ray). Each sample is reconstructed from the LS-PRI
// along u_axis: the spline value at its depth (binary search, linear interpolation) at the four
// pixels around it, interpolated bilinearly. The samples are the knots the mode's hooks walk
// (spline_main.glsl), or whose range the MM modes project (MM_MODE); with PEAKS (the modes of
// maxima and minima, ortho3.rs `Peaks`) an extremum of them gets up to two more knots (in the
// MM modes, an extremum that sets a record of the range so far).
uniform highp sampler2D u_knots;   // RG32F (t, s) of the axis LS-PRI, 4096 wide
uniform highp usampler2D u_index;  // RG32UI, cols × rows: first knot, count
uniform int u_axis;
uniform int u_ua;                  // the image's column and row axes
uniform int u_va;
uniform vec3 u_ext;                // volume box extent (world)
uniform vec3 u_sp;                 // grid spacing
uniform vec3 u_c;
uniform float u_r;
uniform vec3 u_dd;
uniform vec3 u_dr;
uniform vec3 u_du;
uniform int u_slice_axis;          // axis of the slice planes (SLICE_AXIS)
uniform float u_h;
in vec2 v_uv;
out vec4 o_color;

const int KNOT_W = 4096;
vec2 axis_knot(uint k) { return texelFetch(u_knots, ivec2(int(k % uint(KNOT_W)), int(k / uint(KNOT_W))), 0).rg; }

float spline_at(int col, int row, float t) {
  uvec2 ix = texelFetch(u_index, ivec2(col, row), 0).rg;
  if (ix.y == 0u) return 0.0;
  vec2 first = axis_knot(ix.x);
  vec2 last = axis_knot(ix.x + ix.y - 1u);
  if (t <= first.x) return first.y;
  if (t >= last.x) return last.y;
  // The first knot with k.t > t (spline::eval's partition point).
  uint lo = 0u;
  uint hi = ix.y - 1u;
  while (lo < hi) {
    uint mid = (lo + hi) / 2u;
    if (axis_knot(ix.x + mid).x <= t) lo = mid + 1u; else hi = mid;
  }
  vec2 a = axis_knot(ix.x + lo - 1u);
  vec2 b = axis_knot(ix.x + lo);
  return a.y + (b.y - a.y) * ((t - a.x) / (b.x - a.x));
}

float value_at(vec3 p) {
  ivec2 n = textureSize(u_index, 0);
  float qu = clamp(p[u_ua] / u_sp[u_ua], 0.0, float(n.x - 1));
  float qv = clamp(p[u_va] / u_sp[u_va], 0.0, float(n.y - 1));
#ifdef NEAREST_RAY
  // A reduced frame's preview (not ortho3.rs): the nearest ray's spline alone, a quarter of the
  // lookups; its pixels are several rays apart, and the frame is drawn again whole at rest.
  return spline_at(int(floor(qu + 0.5)), int(floor(qv + 0.5)), p[u_axis]);
#endif
  int c0 = min(int(floor(qu)), max(n.x - 2, 0));
  int r0 = min(int(floor(qv)), max(n.y - 2, 0));
  int c1 = min(c0 + 1, n.x - 1);
  int r1 = min(r0 + 1, n.y - 1);
  float fu = qu - float(c0);
  float fv = qv - float(r0);
  float t = p[u_axis];
  float top = spline_at(c0, r0, t) * (1.0 - fu) + spline_at(c1, r0, t) * fu;
  float bot = spline_at(c0, r1, t) * (1.0 - fu) + spline_at(c1, r1, t) * fu;
  return top * (1.0 - fv) + bot * fv;
}

// The ray and its samples: index 0 is the entry, count − 1 the exit, slices in between.
vec3 g_o;
float g_tin;
float g_tout;
int g_m0;
int g_step;
int g_inner;
const float SAME_T = 1e-4;
float slice_t(int m) {
#ifdef SLICE_AXIS
  int a = u_slice_axis;
  return (float(m) * u_h - g_o[a]) / u_dd[a];
#else
  return float(m) * u_h;
#endif
}
bool inner(float t) { return t > g_tin + SAME_T && t < g_tout - SAME_T; }
float sample_t(int i, int count) {
  if (i == 0) return g_tin;
  if (i == count - 1) return g_tout;
  return slice_t(g_m0 + (i - 1) * g_step);
}
vec2 knot(int i, int count) {
  float t = sample_t(i, count);
  return vec2(t, value_at(g_o + t * u_dd));
}

bool setup() {
  g_o = u_c - u_r * u_dd + (v_uv.x - 0.5) * 2.0 * u_r * u_dr + (0.5 - v_uv.y) * 2.0 * u_r * u_du;
  float t0;
  float t1;
  if (!clip_box(g_o, u_dd, u_ext, 2.0 * u_r, t0, t1)) return false;
  g_tin = t0;
  g_tout = t1;
#ifdef SLICE_AXIS
  int a = u_slice_axis;
  float xin = g_o[a] + t0 * u_dd[a];
  float xout = g_o[a] + t1 * u_dd[a];
  int m0 = int(ceil(min(xin, xout) / u_h - 1e-6));
  int m1 = int(floor(max(xin, xout) / u_h + 1e-6));
  if (u_dd[a] < 0.0) { int s = m0; m0 = m1; m1 = s; g_step = -1; } else g_step = 1;
#else
  int m0 = int(ceil(t0 / u_h));
  int m1 = int(floor(t1 / u_h));
  g_step = 1;
#endif
  // Drop the slices that coincide with the ends (at most a couple at each end).
  for (int i = 0; i < 3 && (m1 - m0) * g_step >= 0 && !inner(slice_t(m0)); i++) m0 += g_step;
  for (int i = 0; i < 3 && (m1 - m0) * g_step >= 0 && !inner(slice_t(m1)); i++) m1 -= g_step;
  g_m0 = m0;
  g_inner = max(0, (m1 - m0) * g_step + 1);
  return true;
}

#ifdef PEAKS
// ortho3.rs `parabola_vertex`: the depth of the vertex of the parabola through a, b, c, strictly
// between a and c and apart from all three; false where there is none.
bool parabola_vertex(vec2 a, vec2 b, vec2 c, out float t) {
  float l = b.x - a.x;
  float r = b.x - c.x;
  float den = l * (b.y - c.y) - r * (b.y - a.y);
  t = 0.0;
  if (den == 0.0 || !(c.x > a.x)) return false;
  t = b.x - 0.5 * (l * l * (b.y - c.y) - r * r * (b.y - a.y)) / den;
  float gap = 1e-3 * (c.x - a.x);
  return t > a.x + gap && t < c.x - gap && abs(t - b.x) > gap;
}
vec2 field(float t) { return vec2(t, value_at(g_o + t * u_dd)); }
// ortho3.rs `refine_extrema` / `peak_knots`: slice b's knots in depth order (b, and where `refine`
// and b is an extremum of the slices' values, up to two more from its neighbours a and c); their
// count.
int group(vec2 a, vec2 b, vec2 c, bool refine, out vec2 g[3]) {
  g[0] = b;
  g[1] = b;
  g[2] = b;
  if (!refine) return 1;
  bool mx = b.y > a.y && b.y >= c.y;
  if (!(mx || (b.y < a.y && b.y <= c.y))) return 1;
  float t1;
  if (!parabola_vertex(a, b, c, t1)) return 1;
  vec2 k1 = field(t1);
  bool beyond = mx ? k1.y > b.y : k1.y < b.y;
  vec2 lo = a;
  vec2 p = b;
  vec2 hi = k1;
  if (beyond && t1 < b.x) { lo = a; p = k1; hi = b; }
  else if (beyond) { lo = b; p = k1; hi = c; }
  else if (t1 < b.x) { lo = k1; p = b; hi = c; }
  vec2 e0 = k1;
  vec2 e1 = k1;
  int n = 1;
  float t2;
  if (parabola_vertex(lo, p, hi, t2)) {
    vec2 k2 = field(t2);
    n = 2;
    if (t2 < t1) e0 = k2; else e1 = k2;
  }
  int m = 0;
  if (e0.x < b.x) g[m++] = e0;
  if (n == 2 && e1.x < b.x) g[m++] = e1;
  g[m++] = b;
  if (e0.x > b.x) g[m++] = e0;
  if (n == 2 && e1.x > b.x) g[m++] = e1;
  return m;
}
#endif

void main() {
  if (!setup()) { o_color = vec4(0.0); return; }
  int count = g_inner + 2;
  float lo = 1e30;
  float hi = -1e30;
#ifdef PEAKS
  {
    vec2 a = knot(0, count);
    vec2 b = knot(1, count);
    lo = a.y;
    hi = a.y;
    for (int i = 1; i < count; i++) {
      vec2 c = i + 1 < count ? knot(i + 1, count) : b;
      vec2 g[3];
#ifdef MM_MODE
      // ortho3.rs `Peaks::Records`: the range is the image, so only a record can change it.
      bool refine = i + 1 < count && !(b.y < hi && b.y > lo);
#else
      bool refine = i + 1 < count;
#endif
      int m = group(a, b, c, refine, g);
      for (int j = 0; j < 3; j++) {
        if (j >= m) break;
        lo = min(lo, g[j].y);
        hi = max(hi, g[j].y);
      }
      a = b;
      b = c;
    }
  }
#else
  for (int i = 0; i < count; i++) { float s = knot(i, count).y; lo = min(lo, s); hi = max(hi, s); }
#endif
#ifdef MM_MODE
  o_color = project(range_max(lo, hi));
#else
  vec2 prev = knot(0, count);
#ifdef NEEDS_RANGE
  begin_range(vec2(lo, hi), prev, uint(count), lo, hi);
#else
  begin(vec2(lo, hi), prev, uint(count));
#endif
#ifdef PEAKS
  vec2 a = prev;
  vec2 b = knot(1, count);
  bool go = true;
  for (int i = 1; i < count && go; i++) {
    vec2 c = i + 1 < count ? knot(i + 1, count) : b;
    vec2 g[3];
    int m = group(a, b, c, i + 1 < count, g);
    for (int j = 0; j < 3; j++) {
      if (j >= m) break;
      if (!segment(prev, g[j])) { go = false; break; }
      prev = g[j];
    }
    a = b;
    b = c;
  }
#else
  for (int i = 1; i < count; i++) {
    vec2 k = knot(i, count);
    if (!segment(prev, k)) break;
    prev = k;
  }
#endif
  o_color = finish();
#endif
}
