#version 300 es
// One layered slab image as a quad at its slab's mid depth (lsi.rs `warp_lsi`): the sample's image
// square (side 2R, centred on the bounding-sphere centre c) moved to depth t_mid along the sample's
// direction, projected orthographically into the target camera. v_uv is (0, 0) at the top-left
// corner of the sample's image.
uniform vec3 u_c;
uniform float u_r;
uniform vec3 u_sd;
uniform vec3 u_sr;
uniform vec3 u_su;
uniform vec3 u_dr;
uniform vec3 u_du;
uniform float u_tmid;
uniform int u_n;                   // the sample's image size
out vec2 v_uv;
void main() {
  int v = gl_VertexID;
  vec2 q = vec2((v == 1 || v == 2 || v == 4) ? 1.0 : 0.0, (v == 2 || v == 4 || v == 5) ? 1.0 : 0.0);
  // Beyond the image on each side by more than the half texel where the bilinear footprint fades
  // to zero (the fragment shader finds its own lookup; texels outside the image are transparent).
  q = (q * float(u_n + 4) - 2.0) / float(u_n);
  vec2 xy = vec2(2.0 * q.x - 1.0, 1.0 - 2.0 * q.y) * u_r;
  vec3 rel = (u_tmid - u_r) * u_sd + xy.x * u_sr + xy.y * u_su;
  v_uv = q;
  gl_Position = vec4(dot(rel, u_dr) / u_r, dot(rel, u_du) / u_r, 0.0, 1.0);
}
