#version 330
// Fake ground shadows: each agent's sun-view record, its quad projected along the sun onto the plane of the feet.
uniform mat4 view_proj;
uniform vec3 light_direction;  // unit, towards the sun (y > 0)
uniform float lift;            // m over the feet (above the ground under them)
#generated instance_inputs
out vec3 v_ground;             // the ground point relative to the feet, m
flat out vec2 v_turn;          // (cos, sin) of the heading
#include "common.glsl"
#include "impostor_common.glsl"
#hook declarations
void main() {
    forward_instance();
    int corner = gl_VertexID == 2 ? 3 : (gl_VertexID == 3 ? 2 : gl_VertexID);  // strip order 0 1 3 2
    v_turn = vec2(cos(in_heading), sin(in_heading));
    vec3 local = turn_by(sample_texel(corner, in_sample).xyz, v_turn);
    v_ground = local - light_direction * (local.y / light_direction.y);
    gl_Position = view_proj * vec4(in_position + v_ground + vec3(0.0, lift, 0.0), 1.0);
#hook vertex_end
}
