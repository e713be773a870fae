#version 330
// The city, lit by the shared model; sky and lamps per fragment where the lighting plugin is on, the sun's
// shadows (height map, shadow maps) where the shadow plugin is.
#include "lighting.glsl"
#include "surface_light.glsl"
#include "shadows.glsl"
in vec3 v_normal;
in vec3 v_colour;
in vec3 v_offset;
out vec4 colour;
uniform bool city_lit;  // LightingSettings.city: the sky map and the lamps on the city
#hook declarations
void main() {
    Light l = city_lit ? surface_light(v_offset, v_normal) : open_sky();
    l.sun_visible = surface_sun_visible(v_offset, v_normal);
    vec3 lit = shade_with(v_colour, v_normal, normalize(-v_offset), l);
#hook modulate_colour
    colour = vec4(lit, 1.0);
#hook fragment_end
}
