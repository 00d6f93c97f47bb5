// Emission–absorption with the 2D pre-integrated table (render/emission_absorption.rs `Pre`;
// tf/preint.rs `PreIntegrated2d::segment` and `segment_at_levels`).
uniform highp sampler2D u_pre;     // RGBA32F, m × m: premultiplied rgb, optical depth τ at l_ref
uniform int u_m;
uniform float u_lref;
uniform bool u_at_levels;          // scalars sit exactly on the grid's levels (8-bit stores)

vec4 pre_at(int i, int j) { return texelFetch(u_pre, ivec2(j, i), 0); }

vec4 pre_segment(float sf, float sb, float l) {
  float m1 = float(u_m - 1);
  vec4 e;
  if (u_at_levels) {
    int i = min(int(clamp(sf, 0.0, 1.0) * m1 + 0.5), u_m - 1);
    int j = min(int(clamp(sb, 0.0, 1.0) * m1 + 0.5), u_m - 1);
    e = pre_at(i, j);
  } else {
    float x = clamp(sf, 0.0, 1.0) * m1;
    float y = clamp(sb, 0.0, 1.0) * m1;
    int i = min(int(x), u_m - 2);
    int j = min(int(y), u_m - 2);
    float wx = x - float(i);
    float wy = y - float(j);
    vec4 top = pre_at(i, j) * (1.0 - wy) + pre_at(i, j + 1) * wy;
    vec4 bot = pre_at(i + 1, j) * (1.0 - wy) + pre_at(i + 1, j + 1) * wy;
    e = top * (1.0 - wx) + bot * wx;
  }
  float r = l / u_lref;
  float a_ref = 1.0 - exp(-e.a);
  float a = 1.0 - exp(-e.a * r);
  float k = a_ref > 1e-9 ? a / a_ref : r;
  return vec4(e.rgb * k, a);
}

vec3 g_c;
float g_tr;
void begin(vec2 mm, vec2 first, uint count) { g_c = vec3(0.0); g_tr = 1.0; }
bool segment(vec2 a, vec2 b) {
  float l = b.x - a.x;
  if (l <= 0.0) return true;
  vec4 v = pre_segment(a.y, b.y, l);
  g_c += g_tr * v.rgb;
  g_tr *= 1.0 - v.a;
  return g_tr >= 1e-5;
}
vec4 finish() { return vec4(g_c, 1.0 - g_tr); }
