// Light of a fixed surface (the city's ground and walls) at a camera-relative point, per fragment:
// sky from the ambient map texture (walls read the street in front of them), and every point light of the
// point's tile (the light-index grid of engine/render/lighting_gpu.py, as in tiled forward shading), each
// att (ambient + diffuse max(N.L, 0)) colour, up to MAX_TILE_LIGHTS (256) a tile (and as many of infinite range).
#define MAX_TILE_LIGHTS 256
uniform sampler2D sky_map;       // R32F sky-view factor, linear filtered
uniform vec4 sky_rect;           // map corner relative to the eye (x, z), 1 / map size (x, z), m
uniform float sky_cell;          // m
uniform sampler2D lamp_table;    // RGBA32F: 4 texels a light (PointLights.packed), 256 lights a row
uniform isampler2D lamp_tiles;   // RG32I: (first, count) into lamp_list, one texel a tile
uniform isampler2D lamp_list;    // R32I: light indices, 4096 a row
uniform vec3 lamp_origin;        // the table's origin relative to the eye, m
uniform vec4 lamp_grid;          // tile grid corner relative to the table's origin (x, z), tile size, unused
uniform ivec2 lamp_grid_size;    // tiles (x, z)
uniform ivec2 lamp_unbounded;    // (first, count) in lamp_list of the lights of infinite range (every tile)
float surface_sky(vec3 p, vec3 n) {
    if (!sky_on) return 1.0;
    vec2 at = p.xz + (abs(n.y) < 0.5 ? normalize(n.xz) * sky_cell : vec2(0.0));
    vec2 uv = (at - sky_rect.xy) * sky_rect.zw;
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) return 1.0;
    return texture(sky_map, uv).r;
}
vec4 lamp_texel(int light, int t) { return texelFetch(lamp_table, ivec2(4 * (light % 256) + t, light / 256), 0); }
vec3 lamp_at(int index, vec3 q, vec3 n) {
    // att (ambient + diffuse max(N.L, 0)) colour of the light at list position ``index``, at q (table-relative)
    int light = texelFetch(lamp_list, ivec2(index % 4096, index / 4096), 0).r;
    vec4 a = lamp_texel(light, 0), b = lamp_texel(light, 1), c = lamp_texel(light, 2), e = lamp_texel(light, 3);
    vec3 to_light = a.xyz - q;
    float d2 = dot(to_light, to_light);
    if (d2 >= a.w * a.w) return vec3(0.0);
    float d = sqrt(d2);
    float att = 1.0 / (b.w + c.w * d + e.x * d2);
    float ndl = d > 0.0 ? max(dot(n, to_light / d), 0.0) : 1.0;
    return att * (b.rgb + c.rgb * ndl);
}
vec3 surface_lamps(vec3 p, vec3 n) {
    if (!lamps_on) return vec3(0.0);
    vec3 q = p - lamp_origin;
    n = normalize(n);
    vec3 sum = vec3(0.0);
    for (int k = 0; k < min(lamp_unbounded.y, MAX_TILE_LIGHTS); ++k) sum += lamp_at(lamp_unbounded.x + k, q, n);
    ivec2 tile = ivec2(floor((q.xz - lamp_grid.xy) / lamp_grid.z));
    if (any(lessThan(tile, ivec2(0))) || any(greaterThanEqual(tile, lamp_grid_size))) return sum;
    ivec2 span = texelFetch(lamp_tiles, tile, 0).xy;
    for (int k = 0; k < min(span.y, MAX_TILE_LIGHTS); ++k) sum += lamp_at(span.x + k, q, n);
    return sum;
}
Light surface_light(vec3 p, vec3 n) {
    Light l = open_sky();
    l.sky = surface_sky(p, n);
    l.lamps = surface_lamps(p, n);
    return l;
}
