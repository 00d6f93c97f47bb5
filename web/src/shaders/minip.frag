// MinIP (render/minip.rs): the smallest opacity on [f_min, f_max] (u_negate set), as grey.
vec4 project(vec4 c) { return vec4(c.aaa, 1.0); }
