#version 330
// Near agents: the same palette lookup and the same light as the impostors, the point lights from the vertex
// stage (or, with lamps_per_fragment, the city's per-fragment lamps: the reference the per-agent light is
// measured against).
uniform sampler2D palettes;
uniform bool lamps_per_fragment;
#generated instance_varyings
in vec3 v_normal;
in vec3 v_albedo;
in vec3 v_position;  // camera-relative
in vec3 v_lamps;
in vec3 v_specular;
flat in float v_sky;
flat in int v_region;
out vec4 colour;
#include "lighting.glsl"
#include "surface_light.glsl"
#hook declarations
void main() {
    vec3 base = v_albedo * texelFetch(palettes, ivec2(v_region, i_palette), 0).rgb;
    Light l = Light(v_sky, 1.0, lamps_per_fragment ? surface_lamps(v_position, v_normal) : v_lamps,
                    vec3(0.0, 1.0, 0.0), vec3(0.0));  // no key share left: lamps_at ran per vertex
    vec3 lit = shade_with(base, v_normal, normalize(-v_position), l) + (lamps_per_fragment ? vec3(0.0) : v_specular);
#hook modulate_colour
    colour = vec4(lit, 1.0);
#hook fragment_end
}
