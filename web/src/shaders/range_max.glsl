// Range-max over a uniform TF table read with linear interpolation: the mirror of
// RangeMaxTable::query (crates/pixelray-core/src/tf/range_max/mod.rs). Candidates in scalar
// order: s1, the arg-max of the entries strictly inside (one texel of the n × n grid), s2.
precision highp float;
precision highp int;
uniform highp sampler2D u_tf;      // RGBA32F, n × 1
uniform highp usampler2D u_grid;   // R16UI, n × n: texel (j, i) = arg-max entry over [i, j]
uniform int u_n;
uniform bool u_larger;             // tie rule: the larger scalar wins
uniform bool u_negate;             // range-min (MinIP)

vec4 tf_entry(int i) { return texelFetch(u_tf, ivec2(i, 0), 0); }

vec4 tf_sample(float s) {
  float x = clamp(s, 0.0, 1.0) * float(u_n - 1);
  int i = min(int(x), u_n - 2);
  float w = x - float(i);
  vec4 a = tf_entry(i);
  vec4 b = tf_entry(i + 1);
  return a + (b - a) * w;
}

float tf_key(vec4 c) { return u_negate ? -c.a : c.a; }
bool tf_wins(float cand, float best) { return u_larger ? cand >= best : cand > best; }

vec4 range_max(float s1, float s2) {
  if (s1 > s2) { float t = s1; s1 = s2; s2 = t; }
  float n1 = float(u_n - 1);
  vec4 best = tf_sample(s1);
  vec4 b = tf_sample(s2);
  int lo = int(floor(clamp(s1, 0.0, 1.0) * n1)) + 1;
  int hi = int(ceil(clamp(s2, 0.0, 1.0) * n1)) - 1;
  if (lo <= hi) {
    int e = int(texelFetch(u_grid, ivec2(hi, lo), 0).r);
    vec4 c = tf_entry(e);
    if (tf_wins(tf_key(c), tf_key(best))) best = c;
  }
  if (tf_wins(tf_key(b), tf_key(best))) best = b;
  return best;
}
