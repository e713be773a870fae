#version 330
// Near agents: the keyframe mesh, instanced, turned by the heading. The agent's point lights are evaluated
// here, per vertex (the meshes are dense: about 1 cm triangles), so the fragment stage gets three varyings
// for them rather than the agent's ten lighting lanes.
uniform mat4 view_proj;
in vec3 mesh_position;
in vec3 mesh_normal;
in vec3 mesh_albedo;
in float mesh_region;
#generated instance_inputs
out vec3 v_normal;
out vec3 v_albedo;
out vec3 v_position;  // camera-relative
out vec3 v_lamps;     // the agent's point lights at this vertex (lighting.glsl lamps_at)
out vec3 v_specular;
flat out float v_sky;
flat out int v_region;
#include "common.glsl"
#include "lighting.glsl"
#include "crowd_light.glsl"
#hook declarations
void main() {
    forward_instance();
    v_normal = turn(mesh_normal, in_heading);
    v_albedo = mesh_albedo;
    v_region = int(mesh_region + 0.5);
    v_position = in_position + turn(mesh_position, in_heading);
    Light l = agent_light();
    v_sky = l.sky;
    v_lamps = lamps_at(normalize(v_normal), normalize(-v_position), l, v_specular);
    gl_Position = view_proj * vec4(v_position, 1.0);
#hook vertex_end
}
