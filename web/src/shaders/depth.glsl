// The depth function as a linear spline over normalised depth u = t / diameter (render/depth.rs).
uniform highp sampler2D u_depth;   // RG32F, (u, d) per knot
uniform int u_dn;
uniform bool u_ddec;               // non-increasing: the front-most maximum wins
uniform float u_inv_diam;

vec2 dk(int i) { return texelFetch(u_depth, ivec2(i, 0), 0).rg; }
float d_eval(float u) {
  // partition_point(q.u <= u)
  int i = 0;
  while (i < u_dn && dk(i).x <= u) i++;
  if (i == 0) return dk(0).y;
  if (i == u_dn) return dk(u_dn - 1).y;
  vec2 a = dk(i - 1);
  vec2 b = dk(i);
  if (b.x <= a.x) return b.y;
  return a.y + (b.y - a.y) * (u - a.x) / (b.x - a.x);
}
float d_max_on(float u0, float u1) {
  float lo = min(u0, u1);
  float hi = max(u0, u1);
  float m = max(d_eval(lo), d_eval(hi));
  for (int i = 0; i < u_dn; i++) { vec2 q = dk(i); if (q.x > lo && q.x < hi) m = max(m, q.y); }
  return m;
}
