// Local MIP (render/lmip.rs): the first local maximum at or above the threshold, front to back; the
// global maximum from the MM-PRI otherwise. The search ends where the intensity falls u_prom below
// its running peak (u_prom = 0: where it stops rising, a plateau too).
uniform float u_thr;
uniform float u_prom;
bool g_above;
bool g_done;
float g_peak;
vec2 g_mm;
bool feed(float v) {
  if (g_above) {
    if (v > g_peak) { g_peak = v; return true; }
    if (g_peak - v < u_prom) return true;
    g_done = true;
    return false;
  }
  if (v >= u_thr) { g_above = true; g_peak = v; }
  return true;
}
void begin(vec2 mm, vec2 first, uint count) {
  g_above = false; g_done = false; g_peak = 0.0; g_mm = mm;
  if (count > 0u) feed(tf_sample(first.y).a);
}
bool segment(vec2 a, vec2 b) {
  if (!g_above && range_max(a.y, b.y).a < u_thr) return true;
  int m = tp_count(a, b);
  for (int k = 1; k < m; k++) {
    float t;
    vec4 c;
    tp_point(a, b, k, m, t, c);
    if (!feed(c.a)) return false;
  }
  return true;
}
vec4 finish() {
  float v = (g_above || g_done) ? g_peak : (g_mm.x <= g_mm.y ? range_max(g_mm.x, g_mm.y).a : g_peak);
  return vec4(vec3(v), 1.0);
}
