// Simple depth-shaded MIP (render/dsmip_simple.rs, eq. 11): d(t*) · I with I the spline's largest
// intensity, t* its place with the largest weight; a decreasing d stops at the first segment reaching I.
#define NEEDS_RANGE
float g_global;
float g_best_w;
bool g_found;
void begin_range(vec2 mm, vec2 first, uint count, float lo, float hi) {
  g_global = lo <= hi ? range_max(lo, hi).a : 0.0;
  g_found = false;
  g_best_w = 0.0;
  if (count == 1u) { g_best_w = d_eval(first.x * u_inv_diam); g_found = true; }
}
bool segment(vec2 a, vec2 b) {
  if (g_global <= 0.0 || range_max(a.y, b.y).a < g_global) return true;
  int m = tp_count(a, b);
  float w = -1e30;
  bool hit = false;
  float tp = 0.0;
  for (int k = 0; k < m; k++) {
    float t;
    vec4 c;
    tp_point(a, b, k, m, t, c);
    if (c.a >= g_global) {
      w = max(w, d_eval(t * u_inv_diam));
      if (hit) w = max(w, d_max_on(tp * u_inv_diam, t * u_inv_diam));
      hit = true;
      tp = t;
    } else hit = false;
  }
  if (w > -1e30) {
    g_best_w = g_found ? max(g_best_w, w) : w;
    g_found = true;
    if (u_ddec) return false;
  }
  return true;
}
vec4 finish() { float v = g_found ? g_global * g_best_w : 0.0; return vec4(vec3(v), 1.0); }
