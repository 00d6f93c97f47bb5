// Emission only (render/emission.rs, eq. 14): Σ ∫ rgb·a·density; alpha = the largest channel, clamped.
vec3 g_sum;
void begin(vec2 mm, vec2 first, uint count) { g_sum = vec3(0.0); }
bool segment(vec2 a, vec2 b) { g_sum += it_segment(a.y, b.y, b.x - a.x).rgb; return true; }
vec4 finish() { return vec4(g_sum, clamp(max(g_sum.r, max(g_sum.g, g_sum.b)), 0.0, 1.0)); }
