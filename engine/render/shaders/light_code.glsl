// Decoding an agent's packed point light (engine/render/light_code.py, whose decode() is the reference).
vec3 rgb9e5(int bits) {
    uint v = uint(bits);
    return vec3(float(v & 511u), float((v >> 9u) & 511u), float((v >> 18u) & 511u)) * exp2(float(v >> 27u) - 24.0);
}
float snorm16(uint v) {
    return max(float(int(v) - (v >= 32768u ? 65536 : 0)) / 32767.0, -1.0);
}
vec3 octahedral_unit(vec2 p) {
    // the unit direction of octahedral coordinates p in [-1, 1]^2 (+Y the pole; light_code.octahedral_uv)
    float y = 1.0 - abs(p.x) - abs(p.y);
    if (y < 0.0) p = (1.0 - abs(p.yx)) * vec2(p.x >= 0.0 ? 1.0 : -1.0, p.y >= 0.0 ? 1.0 : -1.0);
    return normalize(vec3(p.x, y, p.y));
}
vec3 octahedral(int bits) {
    uint w = uint(bits);
    return octahedral_unit(vec2(snorm16(w & 65535u), snorm16(w >> 16u)));
}
