#version 330
// The city: flat-shaded triangles, camera-relative.
uniform mat4 view_proj;    // camera-relative
uniform vec3 eye_offset;   // model origin minus eye, m
in vec3 in_vertex;
in vec3 in_normal;
in vec3 in_colour;
out vec3 v_normal;
out vec3 v_colour;
out vec3 v_offset;         // camera-relative position
#hook declarations
void main() {
    v_normal = in_normal;
    v_colour = in_colour;
    v_offset = in_vertex + eye_offset;
    gl_Position = view_proj * vec4(v_offset, 1.0);
#hook vertex_end
}
