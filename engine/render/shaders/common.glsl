// Shared helpers of the crowd programs.
vec3 turn(vec3 p, float h) {  // rotation about +Y by h: +Z goes to (sin h, 0, cos h)
    float c = cos(h), s = sin(h);
    return vec3(c * p.x + s * p.z, p.y, -s * p.x + c * p.z);
}
