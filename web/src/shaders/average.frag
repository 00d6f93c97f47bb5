// Average intensity (render/average.rs): ∫ a dt / (t_out − t_in), as grey.
float g_sum;
float g_len;
float g_first;
void begin(vec2 mm, vec2 first, uint count) { g_sum = 0.0; g_len = 0.0; g_first = count > 0u ? it_value(first.y).r : 0.0; }
bool segment(vec2 a, vec2 b) { float l = b.x - a.x; g_sum += it_segment(a.y, b.y, l).r; g_len += l; return true; }
vec4 finish() { float v = g_len > 0.0 ? g_sum / g_len : g_first; return vec4(vec3(v), 1.0); }
