#version 330
// Fake ground shadows: dark and translucent where the record's silhouette is, seen back along the sun.
uniform vec3 light_direction;
uniform float strength;        // alpha of the shadow: the sun's share of the ground's light
#generated instance_varyings
in vec3 v_ground;
flat in vec2 v_turn;
out vec4 colour;
#include "atlas.glsl"
#include "common.glsl"
#include "impostor_common.glsl"
#hook declarations
void main() {
    vec2 uv = quad_uv(i_sample, 0, vec3(0.0), v_turn, v_ground, light_direction);
    if (uv.x < 0.0 || albedo_at(vec3(uv, page_of(i_sample, 0))).a == 0.0) discard;
    colour = vec4(0.0, 0.0, 0.0, strength);
#hook fragment_end
}
