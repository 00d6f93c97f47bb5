// Walking a segment through the TF table (mirror of render::table_points): the segment's start, the
// table entries strictly inside its scalar range in traversal order, and its end, as (t, s, rgba).
int tp_count(vec2 a, vec2 b) {
  float n1 = float(u_n - 1);
  float x0 = clamp(a.y, 0.0, 1.0) * n1;
  float x1 = clamp(b.y, 0.0, 1.0) * n1;
  int inner = 0;
  if (x1 > x0) inner = max(0, min(int(ceil(x1)) - 1, u_n - 1) - (int(floor(x0)) + 1) + 1);
  else if (x1 < x0) inner = max(0, min(int(ceil(x0)) - 1, u_n - 1) - (int(floor(x1)) + 1) + 1);
  return inner + 2;
}
// Point k of the walk (0: a, count − 1: b).
void tp_point(vec2 a, vec2 b, int k, int count, out float t, out vec4 c) {
  if (k == 0) { t = a.x; c = tf_sample(a.y); return; }
  if (k == count - 1) { t = b.x; c = tf_sample(b.y); return; }
  float n1 = float(u_n - 1);
  int e = b.y > a.y ? int(floor(clamp(a.y, 0.0, 1.0) * n1)) + k : min(int(ceil(clamp(a.y, 0.0, 1.0) * n1)) - 1, u_n - 1) - (k - 1);
  float s = float(e) / n1;
  t = a.x + (b.x - a.x) * ((s - a.y) / (b.y - a.y));
  c = tf_entry(e);
}
