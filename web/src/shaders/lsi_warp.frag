// (After box_clip.glsl; lsi.ts puts the version and precision lines first.)
// A slab image on its quad (lsi_warp.vert), looked up where this pixel's ray meets the quad's plane:
// computed here from the pixel centre rather than interpolated from the rasterised corners (their
// sub-pixel snapping would shift the lookup), then filtered bilinearly with transparent texels
// outside the image (lsi.rs `footprint`); premultiplied RGBA, composited "over" by the blend state.
uniform sampler2DArray u_slabs;
uniform int u_layer;
uniform vec3 u_c;
uniform float u_r;
uniform vec3 u_sd;
uniform vec3 u_sr;
uniform vec3 u_su;
uniform vec3 u_dd;
uniform vec3 u_dr;
uniform vec3 u_du;
uniform float u_tmid;
uniform vec3 u_ext;                // volume box extent (world)
uniform vec2 u_target;             // target image size in pixels
in vec2 v_uv;
out vec4 o_color;
vec4 texel(ivec2 p, int n) {
  if (p.x < 0 || p.y < 0 || p.x >= n || p.y >= n) return vec4(0.0);
  // Slab images are stored with image row 0 at texel row N − 1 (framebuffer rows run bottom-up).
  return texelFetch(u_slabs, ivec3(p.x, n - 1 - p.y, u_layer), 0);
}
void main() {
  int n = textureSize(u_slabs, 0).x;
  float ps = 2.0 * u_r / float(n);
  vec2 xy = (gl_FragCoord.xy / u_target - 0.5) * 2.0 * u_r;
  vec3 o = u_c - u_r * u_dd + xy.x * u_dr + xy.y * u_du;
  // A ray that misses the volume sees nothing (else the bilinear lookup paints past its outline).
  float t_in;
  float t_out;
  if (!clip_box(o, u_dd, u_ext, 2.0 * u_r, t_in, t_out)) discard;
  float t = (dot(u_c - u_r * u_sd - o, u_sd) + u_tmid) / dot(u_dd, u_sd);
  vec3 h = o + t * u_dd - u_c;
  vec2 f = vec2(dot(h, u_sr) / ps + 0.5 * float(n), 0.5 * float(n) - dot(h, u_su) / ps) - 0.5;
  vec2 f0 = floor(f);
  vec2 w = f - f0;
  ivec2 p = ivec2(f0);
  o_color = mix(mix(texel(p, n), texel(p + ivec2(1, 0), n), w.x), mix(texel(p + ivec2(0, 1), n), texel(p + ivec2(1, 1), n), w.x), w.y);
}
