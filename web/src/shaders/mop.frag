// MOP (render/mop.rs): the colour where the largest opacity is reached, premultiplied.
vec4 project(vec4 c) { return vec4(c.rgb * c.a, c.a); }
