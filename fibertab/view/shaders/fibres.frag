#version 330 core
// fibertab view: a fibre-wound surface shaded from a fibertab table (far) or by explicit fibres
// (near), with a transition driven by the fibre period in pixels (MODEL.md §14).
#include "fibertab.glsl"
#include "closeup.glsl"

uniform vec3 u_eye;             // the camera's position (world)
uniform vec3 u_light_dir[2];    // towards each light (world, unit)
uniform float u_light_on[2];
uniform float u_irradiance;     // E of each light
uniform vec3 u_kd;
uniform vec3 u_ks;
uniform float u_ambient;        // times kd
uniform float u_exposure;
uniform int u_encode;           // 1: exposure and sRGB in the shader (a window); 0: linear radiance

uniform int u_model;            // 0 banks1994, 1 poulin1990, 2 hast2006
uniform int u_use_map;          // the topology map perturbs H (the "+ map" mode)
uniform sampler2D u_map;        // the map's texels b in [0, 1] (x across the fibres, y along them)
uniform vec2 u_map_repeat;      // map tiles around the ring and the tube (a mesh: per unit of uv)
uniform float u_map_strength;   // H + strength (0.5 b - 0.25)

uniform int u_surface;          // 0: the torus (uv = major and minor angle), 1: a mesh (uv = texture coordinates)
uniform float u_torus_R;        // the torus' major radius (minor radius 1)
uniform int u_climbs;           // climbs the torus has (2 for R = 5/3)
uniform int u_topology;         // 0: geometric (cos beta = 2^k c), 1: linear (beta = 60 deg s)
uniform float u_height;         // a mesh's H_math
uniform float u_fibres;         // fibres around the torus' outer equator (a mesh: across its v range)

uniform int u_lod;              // 0 auto, 1 fibres everywhere, 2 the table everywhere
uniform float u_lod_near;       // tiles per pixel where the transition to the table starts
uniform float u_lod_far;        // ... and where it is complete
uniform float u_samples_per_tile;
uniform int u_max_samples;

uniform float u_exponent;       // the close-up's lobe: the table's own parameters
uniform int u_blinn;
uniform int u_spec_cos;
uniform float u_pf_d;
uniform float u_pf_h;

in vec3 v_position;
in vec3 v_normal;
in vec3 v_tangent;
in vec2 v_uv;

out vec4 frag;

const float TWO_PI = 6.283185307179586;

// H_math on the torus at minor angle v (fibertab.topology.torus_height), with the climb index k.
float torus_height(float v, out int k)
{
    float c = (u_torus_R + cos(v)) / (u_torus_R + 1.0);
    float level = log2(1.0 / min(c, 1.0));
    k = clamp(int(floor(level + 1e-6)), 0, u_climbs - 1);
    float s = clamp(level - float(k), 0.0, 1.0);
    if (u_topology == 1)
        return 2.0 * sin(3.141592653589793 * s / 3.0);
    float cb = clamp(exp2(-s), 0.5, 1.0);
    return 2.0 * sqrt(max(1.0 - cb * cb, 0.0));
}

// fibertab.view.closeup.tile_shift: delta_0 = 0, delta_{k+1} = (delta_k - 1/2)/2 mod 1/2
float tile_shift(int k)
{
    float d = 0.0;
    for (int i = 0; i < k; ++i)
        d = mod((d - 0.5) * 0.5, 0.5);
    return d;
}

void main()
{
    vec3 N = normalize(v_normal);
    vec3 T = normalize(v_tangent - dot(v_tangent, N) * N);
    vec3 V = normalize(u_eye - v_position);
    if (dot(N, V) < 0.0)
        N = -N;    // the back of a thin mesh
    // the height and the position across the fibres, in tiles (two fibres a tile)
    int k = 0;
    float H = u_height;
    float phase;      // continuous across the surface, tiles at k = 0
    vec2 mapc;
    if (u_surface == 0) {
        H = torus_height(v_uv.y, k);
        phase = v_uv.x * u_fibres / (2.0 * TWO_PI);
        mapc = vec2(u_map_repeat.x * v_uv.x / TWO_PI, u_map_repeat.y * v_uv.y / TWO_PI);
    } else {
        phase = v_uv.y * 0.5 * u_fibres;
        mapc = u_map_repeat * v_uv;
    }
    // Poulin-Fournier's tile is one fibre, and its fibres do not climb: N tiles around the ring
    if (u_model == 1)
        k = 0;
    float scale = u_model == 1 ? 2.0 : exp2(-float(k));
    float xi = phase * scale + tile_shift(k);
    float w = length(vec2(dFdx(phase), dFdy(phase))) * scale;   // tiles per pixel
    if (u_use_map == 1) {
        float b = texture(u_map, mapc).r;
        H = ft_effective_height(H, 0.5 + u_map_strength * (b - 0.5));
    }
    // the level: 0 explicit fibres, 1 the table
    float t = u_lod == 1 ? 0.0 : (u_lod == 2 ? 1.0 : smoothstep(u_lod_near, u_lod_far, w));
    if (u_model == 0)
        t = 1.0;      // Banks' fast method has no cross-section: its table at every distance
    CuProfile prof = u_model == 1 ? cu_poulin(u_pf_d, u_pf_h) : cu_hast(H);
    int count = clamp(int(ceil(w * u_samples_per_tile)), 1, u_max_samples);
    mat3 m = ft_tbn(T, N);
    vec3 V_f = m * V;
    vec3 c = u_ambient * u_kd;
    vec2 on = vec2(u_light_on[0], u_light_on[1]);
    if (t < 1.0) {      // the close-up: one viewing ray per sample, shared by both lights
        vec4 ds = cu_footprint2(xi, w, count, m * u_light_dir[0], m * u_light_dir[1], on, V_f, prof,
                                u_exponent, u_blinn, u_spec_cos);
        vec3 near = on.x * (u_kd * (FT_INV_PI * ds.x) + u_ks * ds.y) + on.y * (u_kd * (FT_INV_PI * ds.z) + u_ks * ds.w);
        c += (1.0 - t) * u_irradiance * near;
    }
    if (t > 0.0) {      // the table, through the include
        for (int i = 0; i < 2; ++i) {
            if (u_light_on[i] != 0.0)
                c += t * u_light_on[i] * u_irradiance * ft_shade_world(u_light_dir[i], V, T, N, H, u_kd, u_ks);
        }
    }
    if (u_encode == 1) {
        c = clamp(c * u_exposure, 0.0, 1.0);
        c = mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));
    }
    frag = vec4(c, 1.0);
}
