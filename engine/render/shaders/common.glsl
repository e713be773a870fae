// Shared helpers of the crowd programs.
vec3 turn_by(vec3 p, vec2 cs) {  // rotation about +Y by the angle whose (cos, sin) is cs
    return vec3(cs.x * p.x + cs.y * p.z, p.y, -cs.y * p.x + cs.x * p.z);
}
vec3 turn(vec3 p, float h) {  // rotation about +Y by h: +Z goes to (sin h, 0, cos h)
    return turn_by(p, vec2(cos(h), sin(h)));
}
