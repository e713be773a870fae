#version 330
// One flat colour per plugin pass (ring under the agent, halo above it).
uniform vec3 marker_colour;
#generated instance_varyings
out vec4 colour;
void main() { colour = vec4(marker_colour, 1.0); }
