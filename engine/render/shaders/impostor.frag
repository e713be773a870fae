#version 330
// Impostors: each pixel's coverage of the nearest sample, blended (antialias; else an alpha test), region colour
// from the agent's palette (one pass for every region), the shared light on the baked normal, optional per-pixel
// depth from the baked depth, from the texture level the selection picked; blended mode mixes the layout's
// neighbouring samples after palette and light, so colour variety survives the blend (alpha-tested).
uniform sampler2DArray normal_pages;
uniform sampler2D palettes;   // (regions, palettes) RGBA8
uniform mat4 view_proj;
uniform bool per_pixel_depth;
uniform bool depth_only;   // shadow casters: no palette, no light
uniform bool blend;
uniform bool antialias;    // the pixel's coverage from 8 taps, blended over the frame (covered_colour)
uniform bool orthographic;
uniform vec3 view_forward;
#generated instance_varyings
in vec3 v_uvz;
flat in ivec4 v_blend_records;
flat in vec4 v_blend_weights;
in vec3 v_position;
flat in vec2 v_turn;
flat in vec3 v_plane_normal;
out vec4 colour;
#include "atlas.glsl"
#include "lighting.glsl"
#include "crowd_light.glsl"
#include "common.glsl"
#include "impostor_common.glsl"
#hook declarations
vec3 surface_at(float towards_eye) {
    // the camera-relative point this fragment shows: the quad point moved along the plane normal by the baked depth
    return v_position + v_plane_normal * towards_eye;
}
struct Surface {
    vec3 base;          // albedo times the region's palette colour
    vec3 normal;        // baked normal, unit-ish, in the template's frame (mirrored where the record is)
    float towards_eye;  // baked depth: m along the plane normal from the quad
};
float coverage_of(vec4 albedo, vec4 baked) {
    // how much of a texel is covered: level 0 all or nothing, the levels above keep the fraction (impostor/lod.py)
    return albedo.a == 0.0 ? 0.0 : (i_lod == 0 ? 1.0 : baked.z);
}
vec3 normal_of(vec4 baked) {
    // a texel's normal: level 0 stores xyz, the levels above octahedral coordinates
    return i_lod == 0 ? baked.xyz * 2.0 - 1.0 : octahedral_unit(baked.xy * 2.0 - 1.0);
}
float surface_of(int record, vec2 uv, out Surface s) {
    // what one record shows at uv, from the instance's level: 1 and its surface, or 0 where it shows nothing
    // (alpha-tested: a texel of a level above 0 shows when it is at least half covered)
    float page = page_of(record, i_lod);
    vec4 albedo = albedo_at(vec3(uv, page));
    s = Surface(vec3(0.0), vec3(0.0, 1.0, 0.0), 0.0);
    if (albedo.a == 0.0) return 0.0;
    vec4 baked = texture(normal_pages, vec3(uv, page));
    if (coverage_of(albedo, baked) < 0.5) return 0.0;
    vec4 extra = sample_texel(6, record);  // mirrored, plane depth, template radius, centre y
    s.towards_eye = (baked.w * 2.0 - 1.0) * extra.z - extra.y;
    if (depth_only) return 1.0;  // a shadow caster: the silhouette and its depth
    int region = region_of(albedo.a);
    s.base = albedo.rgb * texelFetch(palettes, ivec2(region, i_palette), 0).rgb;
    s.normal = normal_of(baked);
    if (extra.x > 0.5) s.normal.x = -s.normal.x;
    return 1.0;
}
vec4 lit_colour(Surface s) {
    // the surface under the agent's light, seen from the eye
    if (depth_only) return vec4(0.0, 0.0, 0.0, 1.0);
    vec3 to_eye = orthographic ? -view_forward : normalize(-v_position);
    vec3 normal = turn_by(s.normal, v_turn);
    Light l = agent_light();
    l.sun_visible = agent_sun_visible(surface_at(s.towards_eye), normal);  // at the baked depth, not on the quad
    vec3 lit = shade_with(s.base, normal, to_eye, l);
#hook modulate_colour
    return vec4(lit, 1.0);
}
vec4 sample_colour(int record, vec2 uv, out float towards_eye) {
    // lit colour of one record at uv (alpha 0 where the record shows nothing)
    Surface s;
    float shown = surface_of(record, uv, s);
    towards_eye = s.towards_eye;
    return shown == 0.0 ? vec4(0.0) : lit_colour(s);
}
vec2 uv_on(int record) {
    // where the eye ray through this fragment meets the record's quad, as uv (outside the quad: -1)
    return quad_uv(record, i_lod, i_position, v_turn, orthographic ? v_position : vec3(0.0),
                   orthographic ? view_forward : v_position);  // camera-relative: a perspective eye is at 0
}
// where in the pixel antialias samples the nearest sample's image: 8 points of an 8-queens pattern (pixels)
const vec2 TAPS[8] = vec2[](vec2(0.0625, -0.1875), vec2(-0.0625, 0.1875), vec2(0.3125, 0.0625), vec2(-0.1875, -0.3125),
                            vec2(-0.3125, 0.3125), vec2(-0.4375, -0.0625), vec2(0.1875, 0.4375), vec2(0.4375, -0.4375));
vec4 covered_colour(out float towards_eye) {
    // the nearest sample seen through the whole pixel, not at its centre: the taps (clamped to the sample's
    // rectangle, so no neighbour in the atlas is read) give the covered fraction, the alpha the frame blends
    // with, and the mean surface of the covered taps (base colour, normal, depth), shaded once
    vec2 uv = v_uvz.xy / v_uvz.z;
    vec2 dx = dFdx(uv), dy = dFdy(uv);
    vec4 rect = rect_of(i_sample, i_lod);
    vec2 half_texel = 0.5 / vec2(textureSize(albedo_pages, 0).xy);
    vec2 lo = min(rect.xy, rect.zw) + half_texel, hi = max(rect.xy, rect.zw) - half_texel;
    float page = page_of(i_sample, i_lod);
    vec3 base = vec3(0.0), normal = vec3(0.0);
    float depth = 0.0, covered = 0.0;
    for (int k = 0; k < 8; ++k) {  // no early exit: on a SIMD rasteriser a branch costs both sides anyway
        vec3 p = vec3(clamp(uv + TAPS[k].x * dx + TAPS[k].y * dy, lo, hi), page);
        vec4 albedo = albedo_at(p);
        vec4 baked = texture(normal_pages, p);
        float shown = coverage_of(albedo, baked);
        int region = max(region_of(albedo.a), 0);
        covered += shown;
        base += shown * albedo.rgb * texelFetch(palettes, ivec2(region, i_palette), 0).rgb;
        normal += shown * normal_of(baked);
        depth += shown * baked.w;
    }
    towards_eye = 0.0;
    if (covered == 0.0) return vec4(0.0);
    vec4 extra = sample_texel(6, i_sample);  // mirrored, plane depth, template radius, centre y
    Surface s = Surface(base / covered, normal, (depth / covered * 2.0 - 1.0) * extra.z - extra.y);
    if (extra.x > 0.5) s.normal.x = -s.normal.x;
    if (dot(s.normal, s.normal) < 1e-8) s.normal = vec3(0.0, 0.0, 1.0);  // opposite normals cancelled: face the quad
    towards_eye = s.towards_eye;
    return vec4(lit_colour(s).rgb, covered / 8.0);
}
void main() {
    float towards_eye;
    vec4 result;
    if (blend) {
        result = vec4(0.0);
        float depth_sum = 0.0;
        for (int k = 0; k < 4; ++k) {
            float w = v_blend_weights[k];
            if (w <= 0.0) continue;
            int record = v_blend_records[k];
            vec2 uv = record == i_sample ? v_uvz.xy / v_uvz.z : uv_on(record);
            if (uv.x < 0.0) continue;
            float d;
            vec4 c = sample_colour(record, uv, d);
            result += w * c;
            depth_sum += w * c.a * d;
        }
        if (result.a < 0.5) discard;
        towards_eye = depth_sum / result.a;
        result = vec4(result.rgb / result.a, 1.0);
    } else if (antialias && !depth_only) {
        result = covered_colour(towards_eye);
        if (result.a == 0.0) discard;
    } else {
        result = sample_colour(i_sample, v_uvz.xy / v_uvz.z, towards_eye);
        if (result.a == 0.0) discard;
    }
    colour = result;
    if (per_pixel_depth) {
        vec4 clip = view_proj * vec4(surface_at(towards_eye), 1.0);
        gl_FragDepth = clamp(clip.z / clip.w * 0.5 + 0.5, 0.0, 1.0);
    } else {
        gl_FragDepth = gl_FragCoord.z;
    }
#hook fragment_end
}
