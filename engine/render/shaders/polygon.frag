#version 330
// Near agents: the same palette lookup and the same light as the impostors, per fragment (or, with
// lamps_per_fragment, every lamp of the city's tiles per fragment: the reference the per-agent light is
// measured against).
uniform sampler2D palettes;
uniform bool lamps_per_fragment;
#generated instance_varyings
in vec3 v_normal;
in vec3 v_albedo;
in vec3 v_position;  // camera-relative
flat in int v_region;
out vec4 colour;
#include "lighting.glsl"
#include "surface_light.glsl"
#include "crowd_light.glsl"
#hook declarations
void main() {
    vec3 base = v_albedo * texelFetch(palettes, ivec2(v_region, i_palette), 0).rgb;
    Light l = agent_light();
    if (lamps_per_fragment) l = Light(l.sky, l.sun_visible, surface_lamps(v_position, v_normal), vec3(0.0, 1.0, 0.0),
                                      vec3(0.0));
    l.sun_visible = agent_sun_visible(v_position, v_normal);
    vec3 lit = shade_with(base, v_normal, normalize(-v_position), l);
#hook modulate_colour
    colour = vec4(lit, 1.0);
#hook fragment_end
}
