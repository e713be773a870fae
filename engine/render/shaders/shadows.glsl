// The sun's visibility at a camera-relative point p with normal n (1 lit, 0 in shadow): the buildings' shadow
// from the shadow height map (engine/city/shadow_height.py), and the shadow maps of the sun's views (cascades,
// 3x3 PCF on hardware-compared depth, normal-offset bias). engine/render/shadow_gpu.py sets every uniform.
#define MAX_CASCADES 3
uniform bool shadow_heights_on;
uniform sampler2D shadow_heights;  // R32F, nearest: absolute height of the shadow top over each cell, m
uniform vec4 shadow_rect;          // map corner relative to the eye (x, z), 1 / map size (x, z), m
uniform float shadow_cell;         // m
uniform float eye_height;          // the eye's y, m (the map holds absolute heights)
uniform bool shadow_map_on;
uniform int shadow_cascades;
uniform sampler2DShadow sun_shadow0, sun_shadow1, sun_shadow2;
uniform mat4 sun_shadow_matrix[MAX_CASCADES];  // camera-relative point -> the cascade's texture (x, y), depth
uniform float sun_shadow_split[MAX_CASCADES];  // view depth, m, up to which each cascade is used
uniform float sun_shadow_offset[MAX_CASCADES]; // normal offset, m (1.5 texels)
uniform float sun_shadow_bias[MAX_CASCADES];   // depth bias in the map's units
uniform float sun_shadow_extent[MAX_CASCADES]; // the used corner of each map: [0, extent]^2 of its texture
uniform vec3 shadow_view_forward;              // the drawing camera's direction
float shadow_top_at(vec2 xz) {
    vec2 uv = (xz - shadow_rect.xy) * shadow_rect.zw;
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThanEqual(uv, vec2(1.0)))) return -1e30;  // nothing casts
    return texture(shadow_heights, uv).r;
}
float surface_shadow_height(vec3 p, vec3 n) {
    // a fixed surface (ground, roof, wall) against the height map; walls read the cell in front of them
    if (!shadow_heights_on) return 1.0;
    vec2 at = p.xz + (abs(n.y) < 0.5 ? normalize(n.xz) * shadow_cell : vec2(0.0));
    return step(shadow_top_at(at) - 0.05, p.y + eye_height);  // 5 cm for the map's sampling
}
float pcf(sampler2DShadow map, vec3 s) {
    vec2 texel = 1.0 / vec2(textureSize(map, 0));
    float sum = 0.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) sum += texture(map, vec3(s.xy + vec2(dx, dy) * texel, s.z));
    return sum / 9.0;
}
float shadow_map_visibility(vec3 p, vec3 n) {
    if (!shadow_map_on) return 1.0;
    float depth = dot(p, shadow_view_forward);
    for (int k = 0; k < MAX_CASCADES; ++k) {
        if (k >= shadow_cascades || depth > sun_shadow_split[k]) continue;
        vec3 s = (sun_shadow_matrix[k] * vec4(p + normalize(n) * sun_shadow_offset[k], 1.0)).xyz;
        if (any(lessThan(s, vec3(0.0))) || any(greaterThan(s, vec3(vec2(sun_shadow_extent[k]), 1.0)))) return 1.0;
        s.z -= sun_shadow_bias[k];
        if (k == 0) return pcf(sun_shadow0, s);
        if (k == 1) return pcf(sun_shadow1, s);
        return pcf(sun_shadow2, s);
    }
    return 1.0;
}
float surface_sun_visible(vec3 p, vec3 n) { return surface_shadow_height(p, n) * shadow_map_visibility(p, n); }
