// The sample table of the impostor programs (texels per record, see crowd_gpu.SAMPLE_TEXELS):
// 0-3 corners, 4 uv rect, 5 (plane normal, page), 6 (mirrored, plane depth, template radius, template centre y),
// 7 corner depths,
// then per texture level k >= 1: 6 + 2k its uv rect, 7 + 2k (its page, -, -, -).
uniform sampler2D samples;
#generated sample_table
vec4 sample_texel(int k, int record) {
    // texel k of a record: records lie SAMPLE_ROW to a row of the table, so any crowd fits a texture's size
    return texelFetch(samples, ivec2(k + SAMPLE_TEXELS * (record % SAMPLE_ROW), record / SAMPLE_ROW), 0);
}
vec4 rect_of(int record, int level) {
    return sample_texel(level == 0 ? 4 : 6 + 2 * level, record);  // one fetch: no branch
}
float page_of(int record, int level) {
    vec4 texel = sample_texel(level == 0 ? 5 : 7 + 2 * level, record);
    return level == 0 ? texel.w : texel.x;
}
vec2 quad_uv(int record, int level, vec3 feet, vec2 heading_cs, vec3 origin, vec3 ray) {
    // where the ray origin + t ray meets the quad of ``record`` standing at ``feet`` turned by the heading whose
    // (cos, sin) is ``heading_cs`` (taken once per instance in the vertex shader, not per fragment), as uv
    // of texture level ``level`` (projective: the depth of the bake eye is affine on the quad); outside: -1
    vec3 c0 = feet + turn_by(sample_texel(0, record).xyz, heading_cs);
    vec3 e1 = turn_by(sample_texel(1, record).xyz, heading_cs) + feet - c0;
    vec3 e3 = turn_by(sample_texel(3, record).xyz, heading_cs) + feet - c0;
    vec3 normal = cross(e1, e3);
    float denom = dot(ray, normal);
    if (abs(denom) < 1e-12) return vec2(-1.0);
    vec3 q = origin + ray * (dot(c0 - origin, normal) / denom) - c0;
    vec2 st = vec2(dot(q, e1) / dot(e1, e1), dot(q, e3) / dot(e3, e3));
    if (any(lessThan(st, vec2(0.0))) || any(greaterThan(st, vec2(1.0)))) return vec2(-1.0);
    vec4 rect = rect_of(record, level);
    vec4 z = sample_texel(7, record);  // corners 0 (u0 v0), 1 (u1 v0), 3 (u0 v1)
    float zp = z.x + st.x * (z.y - z.x) + st.y * (z.w - z.x);
    vec2 uvz = rect.xy * z.x + st.x * (vec2(rect.z, rect.y) * z.y - rect.xy * z.x)
             + st.y * (vec2(rect.x, rect.w) * z.w - rect.xy * z.x);
    return uvz / zp;
}
