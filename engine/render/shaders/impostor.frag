#version 330
// Impostors: alpha test, region colour from the agent's palette (one pass for every region), the shared
// light on the baked normal, optional per-pixel depth from the baked depth; blended mode mixes the layout's
// neighbouring samples after palette and light, so colour variety survives the blend.
uniform sampler2DArray albedo_pages;   // level 0 (full resolution)
uniform sampler2DArray normal_pages;
uniform sampler2DArray albedo_lod1, albedo_lod2, albedo_lod3;  // pre-filtered levels (engine/impostor/lod.py)
uniform sampler2DArray normal_lod1, normal_lod2, normal_lod3;
uniform sampler2D palettes;   // (regions, palettes) RGBA8
uniform mat4 view_proj;
uniform bool per_pixel_depth;
uniform bool depth_only;   // shadow casters: no palette, no light
uniform bool blend;
uniform float template_radius;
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
#include "lighting.glsl"
#include "crowd_light.glsl"
#include "common.glsl"
#include "impostor_common.glsl"
#hook declarations
vec4 albedo_at(vec3 p) {
    if (i_lod == 1) return texture(albedo_lod1, p);
    if (i_lod == 2) return texture(albedo_lod2, p);
    if (i_lod == 3) return texture(albedo_lod3, p);
    return texture(albedo_pages, p);
}
vec4 normal_at(vec3 p) {
    if (i_lod == 1) return texture(normal_lod1, p);
    if (i_lod == 2) return texture(normal_lod2, p);
    if (i_lod == 3) return texture(normal_lod3, p);
    return texture(normal_pages, p);
}
vec3 surface_at(float towards_eye) {
    // the camera-relative point this fragment shows: the quad point moved along the plane normal by the baked depth
    return v_position + v_plane_normal * towards_eye;
}
vec4 sample_colour(int record, vec2 uv, out float towards_eye) {
    // lit colour of one record at uv (alpha 0 where the record shows nothing), from the instance's level
    float page = page_of(record, i_lod);
    vec4 albedo = albedo_at(vec3(uv, page));
    towards_eye = 0.0;
    if (albedo.a == 0.0) return vec4(0.0);
    vec4 baked = normal_at(vec3(uv, page));
    vec4 extra = texelFetch(samples, ivec2(6, record), 0);  // mirrored, plane depth
    towards_eye = (baked.w * 2.0 - 1.0) * template_radius - extra.y;
    if (depth_only) return vec4(0.0, 0.0, 0.0, 1.0);  // a shadow caster: the silhouette and its depth
    int region = int(albedo.a * 255.0 + 0.5) - 1;
    vec3 base = albedo.rgb * texelFetch(palettes, ivec2(region, i_palette), 0).rgb;
    vec3 n = baked.xyz * 2.0 - 1.0;
    if (extra.x > 0.5) n.x = -n.x;
    vec3 to_eye = orthographic ? -view_forward : normalize(-v_position);
    vec3 normal = turn_by(n, v_turn);
    Light l = agent_light();
    l.sun_visible = agent_sun_visible(surface_at(towards_eye), normal);  // at the baked depth, not on the quad
    vec3 lit = shade_with(base, normal, to_eye, l);
#hook modulate_colour
    return vec4(lit, 1.0);
}
vec2 uv_on(int record) {
    // where the eye ray through this fragment meets the record's quad, as uv (outside the quad: -1)
    return quad_uv(record, i_lod, i_position, v_turn, orthographic ? v_position : vec3(0.0),
                   orthographic ? view_forward : v_position);  // camera-relative: a perspective eye is at 0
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
