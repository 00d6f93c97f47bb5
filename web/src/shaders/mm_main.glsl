// The MM-mode loop: one range query per pixel of the MM-PRI; empty pixels (min > max) are
// transparent black. Each mode file defines `vec4 project(vec4 c)` from the query's RGBA.
uniform highp sampler2D u_mm;      // RG32F: (min, max) per pixel, row 0 at the top
in vec2 v_uv;
out vec4 o_color;
void main() {
  ivec2 size = textureSize(u_mm, 0);
  ivec2 p = ivec2(v_uv * vec2(size));
  vec2 mm = texelFetch(u_mm, p, 0).rg;
  if (!(mm.x <= mm.y)) { o_color = vec4(0.0); return; }
  o_color = project(range_max(mm.x, mm.y));
}
