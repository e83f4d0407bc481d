#version 330 core
// fibertab view: every mesh vertex carries its position, normal and fibre tangent in world space and
// its surface coordinates (the torus: the major and minor angles u, v; a mesh: its texture coordinates).
uniform mat4 u_view_proj;

in vec3 in_position;
in vec3 in_normal;
in vec3 in_tangent;
in vec2 in_uv;

out vec3 v_position;
out vec3 v_normal;
out vec3 v_tangent;
out vec2 v_uv;

void main()
{
    v_position = in_position;
    v_normal = in_normal;
    v_tangent = in_tangent;
    v_uv = in_uv;
    gl_Position = u_view_proj * vec4(in_position, 1.0);
}
