#version 330
// Near agents: the same palette lookup and the same light as the impostors.
uniform sampler2D palettes;
#generated instance_varyings
in vec3 v_normal;
in vec3 v_albedo;
flat in int v_region;
out vec4 colour;
#include "lighting.glsl"
#hook declarations
void main() {
    vec3 base = v_albedo * texelFetch(palettes, ivec2(v_region, i_palette), 0).rgb;
    vec3 lit = shade(base, v_normal);
#hook modulate_colour
    colour = vec4(lit, 1.0);
#hook fragment_end
}
