#version 330
// A flat square above the head of each glowing agent (the glow plugin's pass); others are moved off screen.
uniform mat4 view_proj;
in vec3 shape_vertex;
#generated instance_inputs
void main() {
    forward_instance();
    gl_Position = in_glow > 0.0 ? view_proj * vec4(in_position + shape_vertex, 1.0) : vec4(2.0, 2.0, 2.0, 1.0);
}
