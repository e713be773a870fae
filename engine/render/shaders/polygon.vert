#version 330
// Near agents: the keyframe mesh, instanced, turned by the heading.
uniform mat4 view_proj;
in vec3 mesh_position;
in vec3 mesh_normal;
in vec3 mesh_albedo;
in float mesh_region;
#generated instance_inputs
out vec3 v_normal;
out vec3 v_albedo;
out vec3 v_position;  // camera-relative
flat out int v_region;
#include "common.glsl"
#hook declarations
void main() {
    forward_instance();
    v_normal = turn(mesh_normal, in_heading);
    v_albedo = mesh_albedo;
    v_region = int(mesh_region + 0.5);
    v_position = in_position + turn(mesh_position, in_heading);
    gl_Position = view_proj * vec4(v_position, 1.0);
#hook vertex_end
}
