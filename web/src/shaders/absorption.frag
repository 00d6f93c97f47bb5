// Absorption only (render/absorption.rs, eq. 15): a black absorber of opacity 1 − exp(−Σ ∫ a·density).
float g_tau;
void begin(vec2 mm, vec2 first, uint count) { g_tau = 0.0; }
bool segment(vec2 a, vec2 b) { g_tau += it_segment(a.y, b.y, b.x - a.x).r; return true; }
vec4 finish() { return vec4(0.0, 0.0, 0.0, 1.0 - exp(-g_tau)); }
