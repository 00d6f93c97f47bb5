// Emission–absorption from the LS-PRI with the 2D pre-integrated table (render/emission_absorption.rs,
// `Pre`; tf/preint.rs `PreIntegrated2d::segment` / `segment_at_levels`). Knots live in the compact 2D
// knot texture, each pixel's (first knot, count) in the index texture (seed §8.4.2).
precision highp float;
precision highp int;
uniform highp sampler2D u_knots;   // RG32F, (t, s), KNOT_TEX_WIDTH wide
uniform highp usampler2D u_index;  // RG32UI, N × N: first knot, count
uniform highp sampler2D u_pre;     // RGBA32F, m × m: premultiplied rgb, optical depth τ at l_ref
uniform int u_m;
uniform float u_lref;
uniform bool u_at_levels;          // scalars sit exactly on the grid's levels (8-bit stores)
in vec2 v_uv;
out vec4 o_color;

const int KNOT_W = 4096;
vec2 knot(uint k) { return texelFetch(u_knots, ivec2(int(k % uint(KNOT_W)), int(k / uint(KNOT_W))), 0).rg; }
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

void main() {
  ivec2 size = textureSize(u_index, 0);
  ivec2 p = ivec2(v_uv * vec2(size));
  uvec2 ix = texelFetch(u_index, p, 0).rg;
  vec3 c = vec3(0.0);
  float tr = 1.0;
  if (ix.y == 0u) { o_color = vec4(0.0); return; }
  vec2 prev = knot(ix.x);
  for (uint j = 1u; j < ix.y; j++) {
    vec2 k = knot(ix.x + j);
    float l = k.x - prev.x;
    if (l > 0.0) {
      vec4 v = pre_segment(prev.y, k.y, l);
      c += tr * v.rgb;
      tr *= 1.0 - v.a;
      if (tr < 1e-5) break;
    }
    prev = k;
  }
  o_color = vec4(c, 1.0 - tr);
}
