// The stretch [t_in, t_out] of the ray o + t·d, 0 ≤ t ≤ depth, inside the volume box [0, ext]
// (camera.rs `VolumeBox::clip`); false where the ray misses the box.
bool clip_box(vec3 o, vec3 d, vec3 ext, float depth, out float t_in, out float t_out) {
  t_in = 0.0;
  t_out = depth;
  for (int a = 0; a < 3; a++) {
    if (abs(d[a]) < 1e-12) {
      if (o[a] < 0.0 || o[a] > ext[a]) return false;
    } else {
      float ta = (0.0 - o[a]) / d[a];
      float tb = (ext[a] - o[a]) / d[a];
      t_in = max(t_in, min(ta, tb));
      t_out = min(t_out, max(ta, tb));
    }
  }
  return t_out > t_in;
}
