#version 330
// Impostors: one instanced quad per agent; the quad comes from the sample table (turned by the heading),
// it is not a camera-facing billboard.
uniform mat4 view_proj;
uniform bool blend;         // blended mode: the layout's neighbouring samples, weighted
uniform int views;          // samples per keyframe
uniform bool orthographic;
uniform vec3 view_forward;  // the view's direction (orthographic views see every agent along it)
#generated instance_inputs
out vec3 v_uvz;             // (u z, v z, z), z the corner's depth from the bake eye: uv = xy / z (projective)
flat out ivec4 v_blend_records;
flat out vec4 v_blend_weights;
out vec3 v_position;
flat out vec2 v_turn;       // (cos, sin) of the heading, once per instance
flat out vec3 v_plane_normal;  // the quad's normal (the bake eye's direction), turned
#include "common.glsl"
#include "impostor_common.glsl"
#generated layout_blend
#hook declarations
void main() {
    forward_instance();
    int record = i_sample;
    v_blend_records = ivec4(record);
    v_blend_weights = vec4(1.0, 0.0, 0.0, 0.0);
    if (blend && LAYOUT_BLENDS == 1) {
        float centre_y = sample_texel(6, record).w;  // the template's centre above the feet, m
        vec3 towards = orthographic ? -view_forward : -(in_position + vec3(0.0, centre_y, 0.0));
        ivec4 neighbours;
        layout_blend(turn(towards, -in_heading), neighbours, v_blend_weights);
        v_blend_records = neighbours + (record / views) * views;
    }
    int corner = gl_VertexID == 2 ? 3 : (gl_VertexID == 3 ? 2 : gl_VertexID);  // strip order 0 1 3 2
    vec3 local = sample_texel(corner, record).xyz;
    vec4 rect = rect_of(record, i_lod);
    float z = sample_texel(7, record)[corner];
    v_uvz = vec3(vec2(corner == 1 || corner == 2 ? rect.z : rect.x, corner >= 2 ? rect.w : rect.y) * z, z);
    v_turn = vec2(cos(in_heading), sin(in_heading));
    v_plane_normal = turn_by(sample_texel(5, record).xyz, v_turn);
    v_position = in_position + turn_by(local, v_turn);
    gl_Position = view_proj * vec4(v_position, 1.0);
#hook vertex_end
}
