// Emission–absorption with the 2D pre-integrated table (render/emission_absorption.rs `Pre`;
// tf/preint.rs `PreIntegrated2d::segment` and `segment_at_levels`).
uniform highp sampler2D u_pre;     // RGBA32F, m × m: premultiplied rgb, optical depth τ at l_ref
uniform int u_m;
uniform float u_lref;
uniform bool u_at_levels;          // scalars sit exactly on the grid's levels (8-bit stores)

// A segment longer than SPLIT_X reference lengths whose optical depth is above SPLIT_TAU is
// composited in ceil(x / SPLIT_X) pieces, at most SPLIT_MAX (emission_absorption.rs `pieces`).
const float SPLIT_X = 4.0;
const float SPLIT_TAU = 0.1;
const int SPLIT_MAX = 4;

vec4 pre_at(int i, int j) { return texelFetch(u_pre, ivec2(j, i), 0); }
int level_at(float s) { return min(int(clamp(s, 0.0, 1.0) * float(u_m - 1) + 0.5), u_m - 1); }

// The table's entry for a segment from scalar sf to sb (at its levels, or read bilinearly).
vec4 pre_entry(float sf, float sb) {
  if (u_at_levels) return pre_at(level_at(sf), level_at(sb));
  float m1 = float(u_m - 1);
  float x = clamp(sf, 0.0, 1.0) * m1;
  float y = clamp(sb, 0.0, 1.0) * m1;
  int i = min(int(x), u_m - 2);
  int j = min(int(y), u_m - 2);
  float wx = x - float(i);
  float wy = y - float(j);
  vec4 top = pre_at(i, j) * (1.0 - wy) + pre_at(i, j + 1) * wy;
  vec4 bot = pre_at(i + 1, j) * (1.0 - wy) + pre_at(i + 1, j + 1) * wy;
  return top * (1.0 - wx) + bot * wx;
}

// An entry scaled to r reference lengths: premultiplied colour and opacity.
vec4 pre_scale(vec4 e, float r) {
  float a_ref = 1.0 - exp(-e.a);
  float a = 1.0 - exp(-e.a * r);
  float k = a_ref > 1e-9 ? a / a_ref : r;
  return vec4(e.rgb * k, a);
}

// The level at the end of piece r of k from level i to j (emission_absorption.rs `piece_level`).
int piece_level(int i, int j, int r, int k) {
  int num = (j - i) * r;
  int sgn = num > 0 ? 1 : (num < 0 ? -1 : 0);
  return i + (2 * num + sgn * k) / (2 * k);
}

// On the levels the core composites the length its 16-bit length code stands for
// (tf/levels `length_code`, `length_bits` × LENGTH_CODE_SCALE): the same length here.
float coded_length(float l) {
  uint r = floatBitsToUint(l) + (1u << 12);
  int field = clamp(int(r >> 23) - 95, 0, 63);
  uint code = (uint(field) << 10) | ((r >> 13) & 0x3ffu);
  return uintBitsToFloat(code << 13) * 39614081257132168796771975168.0;
}

vec3 g_c;
float g_tr;
void begin(vec2 mm, vec2 first, uint count) { g_c = vec3(0.0); g_tr = 1.0; }
void composite(vec4 v) {
  g_c += g_tr * v.rgb;
  g_tr *= 1.0 - v.a;
}
bool segment(vec2 a, vec2 b) {
  float l = b.x - a.x;
  if (l <= 0.0) return true;
  vec4 e = pre_entry(a.y, b.y);
  float x = (u_at_levels ? coded_length(l) : l) * (1.0 / u_lref);
  int k = x > SPLIT_X && e.a * x > SPLIT_TAU ? min(int(ceil(x * (1.0 / SPLIT_X))), SPLIT_MAX) : 1;
  if (k == 1) {
    composite(pre_scale(e, x));
  } else {
    // In pieces, their inner ends at the table's grid levels (the core's `piece_level`).
    float xk = x / float(k);
    int li = level_at(a.y);
    int lj = level_at(b.y);
    float sa = a.y;
    for (int r = 1; r <= SPLIT_MAX; r++) {
      if (r > k) break;
      float sb = r == k ? b.y : float(piece_level(li, lj, r, k)) / float(u_m - 1);
      composite(pre_scale(pre_entry(sa, sb), xk));
      sa = sb;
    }
  }
  return g_tr >= 1.0 / 4096.0; // OPAQUE_T of render/emission_absorption/mod.rs
}
vec4 finish() { return vec4(g_c, 1.0 - g_tr); }
