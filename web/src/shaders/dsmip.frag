// Depth-shaded MIP (render/dsmip.rs, eq. 12, T_lin form): segments cut at depth knots and TF knots;
// on each piece the product of two linear functions peaks at an end or at the parabola's vertex.
#define NEEDS_RANGE
uniform highp sampler2D u_tfk;     // RGBA32F, 2 texels per TF knot: (s, 0, 0, 0), rgba
uniform int u_tfn;
float tk_s(int i) { return texelFetch(u_tfk, ivec2(2 * i, 0), 0).r; }
float tk_a(int i) { return texelFetch(u_tfk, ivec2(2 * i + 1, 0), 0).a; }
float tlin_eval(float s) {
  int i = 0;
  while (i < u_tfn && tk_s(i) <= s) i++;
  if (i == 0) return tk_a(0);
  if (i == u_tfn) return tk_a(u_tfn - 1);
  float w = (s - tk_s(i - 1)) / (tk_s(i) - tk_s(i - 1));
  return tk_a(i - 1) + (tk_a(i) - tk_a(i - 1)) * w;
}
// The spline range-max (SplineRangeMax::query) of the opacity.
float tlin_max(float s1, float s2) {
  float lo = min(s1, s2);
  float hi = max(s1, s2);
  float m = max(tlin_eval(lo), tlin_eval(hi));
  for (int i = 0; i < u_tfn; i++) { float s = tk_s(i); if (s > lo && s < hi) m = max(m, tk_a(i)); }
  return m;
}
float g_global;
float g_best;
void begin_range(vec2 mm, vec2 first, uint count, float lo, float hi) {
  g_global = lo <= hi ? tlin_max(lo, hi) : 0.0;
  g_best = 0.0;
  if (count == 1u) g_best = tlin_max(first.y, first.y) * d_eval(first.x * u_inv_diam);
}
float piece_part(vec2 a, vec2 b, float t0, float t1) {
  float sa = b.x > a.x ? a.y + (b.y - a.y) * ((t0 - a.x) / (b.x - a.x)) : a.y;
  float sb = b.x > a.x ? a.y + (b.y - a.y) * ((t1 - a.x) / (b.x - a.x)) : a.y;
  float sm = 0.5 * (sa + sb);
  int j = 0;
  while (j < u_tfn && tk_s(j) <= sm) j++;
  float i1, i2;
  if (j == 0) { i1 = tk_a(0); i2 = i1; }
  else if (j == u_tfn) { i1 = tk_a(u_tfn - 1); i2 = i1; }
  else {
    float ls = tk_s(j - 1), rs = tk_s(j), la = tk_a(j - 1), ra = tk_a(j);
    if (rs > ls) { i1 = la + (ra - la) * ((sa - ls) / (rs - ls)); i2 = la + (ra - la) * ((sb - ls) / (rs - ls)); }
    else { i1 = ra; i2 = ra; }
  }
  float d1 = d_eval(t0 * u_inv_diam);
  float d2 = d_eval(t1 * u_inv_diam);
  float best = max(i1 * d1, i2 * d2);
  float qa = (i2 - i1) * (d2 - d1);
  float qb = (i2 - i1) * d1 + (d2 - d1) * i1;
  if (qa < 0.0) {
    float v = -qb / (2.0 * qa);
    if (v > 0.0 && v < 1.0) best = max(best, qa * v * v + qb * v + i1 * d1);
  }
  return best;
}
// A piece with no depth knot inside: cut further at the TF knots it crosses, in depth order.
float piece(vec2 a, vec2 b) {
  float s0 = min(a.y, b.y);
  float s1 = max(a.y, b.y);
  float best = 0.0;
  float prev = a.x;
  if (b.y != a.y) {
    bool up = b.y > a.y;
    for (int q = 0; q < u_tfn; q++) {
      int i = up ? q : u_tfn - 1 - q;
      float s = tk_s(i);
      if (s <= s0 || s >= s1) continue;
      float t = a.x + (b.x - a.x) * ((s - a.y) / (b.y - a.y));
      best = max(best, piece_part(a, b, prev, t));
      prev = t;
    }
  }
  return max(best, piece_part(a, b, prev, b.x));
}
bool segment(vec2 a, vec2 b) {
  float k = u_inv_diam;
  if (u_ddec && g_global * d_eval(a.x * k) <= g_best) return false;
  if (tlin_max(a.y, b.y) * d_max_on(a.x * k, b.x * k) <= g_best) return true;
  vec2 prev = a;
  for (int i = 0; i < u_dn; i++) {
    float u = dk(i).x;
    if (u <= a.x * k || u >= b.x * k) continue;
    float t = u / k;
    float w = b.x > a.x ? (t - a.x) / (b.x - a.x) : 0.0;
    vec2 m = vec2(t, a.y + (b.y - a.y) * w);
    g_best = max(g_best, piece(prev, m));
    prev = m;
  }
  g_best = max(g_best, piece(prev, b));
  return true;
}
vec4 finish() { return vec4(vec3(g_best), 1.0); }
