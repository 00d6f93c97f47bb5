#version 300 es
// One warped sample, weighted, added to the blend of nearby samples (lsi.rs `warp_lsi`).
precision highp float;
uniform sampler2D u_img;
uniform float u_w;
in vec2 v_uv;
out vec4 o_color;
void main() {
  ivec2 size = textureSize(u_img, 0);
  o_color = u_w * texelFetch(u_img, ivec2(int(v_uv.x * float(size.x)), size.y - 1 - int(v_uv.y * float(size.y))), 0);
}
