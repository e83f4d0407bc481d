#version 330 core
// The benchmark's baseline: a plain Blinn-Phong pass of the same mesh under the same lights
// (Lambert kd/pi N.L + ks (N.h)^n), no tables and no fibres.
uniform vec3 u_eye;
uniform vec3 u_light_dir[2];
uniform float u_light_on[2];
uniform float u_irradiance;
uniform vec3 u_kd;
uniform vec3 u_ks;
uniform float u_ambient;
uniform float u_exponent;
uniform float u_exposure;
uniform int u_encode;

in vec3 v_position;
in vec3 v_normal;
in vec3 v_tangent;
in vec2 v_uv;

out vec4 frag;

void main()
{
    vec3 N = normalize(v_normal);
    vec3 V = normalize(u_eye - v_position);
    vec3 c = u_ambient * u_kd;
    for (int i = 0; i < 2; ++i) {
        vec3 L = u_light_dir[i];
        float nl = max(dot(N, L), 0.0);
        float nh = max(dot(N, normalize(L + V)), 0.0);
        c += u_light_on[i] * u_irradiance * nl * (u_kd * 0.3183098861837907 + u_ks * pow(nh, u_exponent));
    }
    if (u_encode == 1) {
        c = clamp(c * u_exposure, 0.0, 1.0);
        c = mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));
    }
    frag = vec4(c, 1.0);
}
