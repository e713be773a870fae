#version 330
// A ground ring under each selected agent (the tint plugin's pass).
uniform mat4 view_proj;
in vec3 shape_vertex;
#generated instance_inputs
void main() {
    forward_instance();
    gl_Position = view_proj * vec4(in_position + shape_vertex, 1.0);
}
