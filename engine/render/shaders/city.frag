#version 330
// The city, lit by the shared model; sky and lamps per fragment where the lighting plugin is on.
#include "lighting.glsl"
#include "surface_light.glsl"
in vec3 v_normal;
in vec3 v_colour;
in vec3 v_offset;
out vec4 colour;
#hook declarations
void main() {
    vec3 lit = shade_with(v_colour, v_normal, normalize(-v_offset), surface_light(v_offset, v_normal));
#hook modulate_colour
    colour = vec4(lit, 1.0);
#hook fragment_end
}
