// MIP (render/mip.rs): the largest opacity on [f_min, f_max], as grey.
vec4 project(vec4 c) { return vec4(c.aaa, 1.0); }
