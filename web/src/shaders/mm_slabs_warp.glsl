// Off-sample mip / mop / minip from one sample's layered MM slabs (lsi.rs `warp_mm_slabs`): the
// target pixel's ray meets each slab's quad (at the slab's mid depth, in the sample's image
// orientation) at one point; the four texels around it are classified with the range-max table
// (the mode's `project`) and filtered bilinearly, and the slabs combine with MAX of the intensity
// (mip), the fragment of largest opacity (mop) or MIN over non-empty texels of fragments at least
// half covered (minip).
precision highp sampler2DArray;
uniform sampler2DArray u_slabs;    // RG32F: (min, max) per slab, image row 0 at texel row N − 1
uniform int u_k;
uniform float u_mid[64];
uniform vec3 u_c;
uniform float u_r;
uniform vec3 u_sd;
uniform vec3 u_sr;
uniform vec3 u_su;
uniform vec3 u_dd;
uniform vec3 u_dr;
uniform vec3 u_du;
uniform int u_mode;                // 0 mip, 1 mop, 2 minip
uniform vec3 u_ext;                // volume box extent (world)
in vec2 v_uv;
out vec4 o_color;
void main() {
  int ns = textureSize(u_slabs, 0).x;
  float ps = 2.0 * u_r / float(ns);
  vec3 o = u_c - u_r * u_dd + (v_uv.x - 0.5) * 2.0 * u_r * u_dr + (0.5 - v_uv.y) * 2.0 * u_r * u_du;
  // A ray that misses the volume sees nothing (else the bilinear lookups paint past its outline).
  float t_in;
  float t_out;
  if (!clip_box(o, u_dd, u_ext, 2.0 * u_r, t_in, t_out)) {
    o_color = vec4(0.0);
    return;
  }
  float cosv = dot(u_dd, u_sd);
  float base = dot(u_c - u_r * u_sd - o, u_sd);
  bool any = false;
  vec4 best = vec4(0.0);
  for (int j = 0; j < 64; j++) {
    if (j >= u_k) break;
    float t = (base + u_mid[j]) / cosv;
    vec3 h = o + t * u_dd - u_c;
    float fx = dot(h, u_sr) / ps + 0.5 * float(ns) - 0.5;
    float fy = 0.5 * float(ns) - dot(h, u_su) / ps - 0.5;
    float x0 = floor(fx);
    float y0 = floor(fy);
    float wx = fx - x0;
    float wy = fy - y0;
    vec4 v = vec4(0.0);
    float wfull = 0.0;
    for (int c = 0; c < 4; c++) {
      int ox = c & 1;
      int oy = c >> 1;
      float w = (ox == 1 ? wx : 1.0 - wx) * (oy == 1 ? wy : 1.0 - wy);
      int xi = int(x0) + ox;
      int yi = int(y0) + oy;
      if (xi < 0 || yi < 0 || xi >= ns || yi >= ns || w <= 1e-6) continue;
      vec2 mm = texelFetch(u_slabs, ivec3(xi, ns - 1 - yi, j), 0).rg;
      if (!(mm.x <= mm.y)) continue;
      v += w * project(range_max(mm.x, mm.y));
      wfull += w;
    }
    if (wfull <= 0.0 || (u_mode == 2 && wfull < 0.5)) continue;
    if (!any) {
      best = u_mode == 2 ? vec4(v.rgb / wfull, 1.0) : v;
      any = true;
    } else if (u_mode == 0) {
      best = max(best, v);
    } else if (u_mode == 1) {
      if (v.a > best.a) best = v;
    } else {
      best = vec4(min(best.rgb, v.rgb / wfull), 1.0);
    }
  }
  o_color = best;
}
