// Running integrals of TF channels (mirror of tf/preint.rs `IntegralTable`): per entry the channel
// values (u_val) and F at the entry (u_cum), so the integral over a linear segment is exact (eq. 13).
uniform highp sampler2D u_val;     // RGBA32F, n × 1
uniform highp sampler2D u_cum;     // RGBA32F, n × 1
uniform int u_vn;

vec4 it_value(float s) {
  float x = clamp(s, 0.0, 1.0) * float(u_vn - 1);
  int i = min(int(x), u_vn - 2);
  float w = x - float(i);
  vec4 a = texelFetch(u_val, ivec2(i, 0), 0);
  vec4 b = texelFetch(u_val, ivec2(i + 1, 0), 0);
  return a + (b - a) * w;
}
vec4 it_running(float s) {
  float h = 1.0 / float(u_vn - 1);
  float x = clamp(s, 0.0, 1.0) * float(u_vn - 1);
  int i = min(int(x), u_vn - 2);
  float w = x - float(i);
  vec4 a = texelFetch(u_val, ivec2(i, 0), 0);
  vec4 b = texelFetch(u_val, ivec2(i + 1, 0), 0);
  return texelFetch(u_cum, ivec2(i, 0), 0) + h * (a * w + 0.5 * (b - a) * w * w);
}
vec4 it_segment(float sf, float sb, float l) {
  if (abs(sb - sf) < 1e-7) return it_value(0.5 * (sf + sb)) * l;
  return l * (it_running(sb) - it_running(sf)) / (sb - sf);
}
