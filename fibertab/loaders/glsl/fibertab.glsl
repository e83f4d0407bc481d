// fibertab.glsl: look fibertab tables up in a shader (GLSL 3.30 core or later).
//
// The same lookup as the Python loader (fibertab.Table.eval) and docs/FORMAT.md: multilinear in
// the axes' own samples, clamped outside the outermost ones. A table is uploaded by
// fibertab.gl.upload() as
//   ft_data  sampler2DArray, RG32F: texel (x, y, layer) holds cell c = x + W*(y + R*layer) of the
//            unfolded table, c = sum_a i_a * ft_stride[a] over the canonical axes
//            (theta_l, phi_l, theta_v, phi_e[, H]); .r = diffuse, .g = specular;
//   ft_axes  sampler2D, R32F: texel (i, a) is sample i of axis a (the axes need not be uniform);
// and the uniforms below. Directions are in the fibre frame (T, B, N): T the fibre tangent,
// N the surface normal, B = N x T; L towards the light and V towards the viewer.
//
//   #version 330 core
//   (this file, pasted here: fibertab.gl.expand_includes() replaces an include line naming it,
//    and fibertab.gl.register_include(ctx) lets moderngl's own include directive find it)
//   ...
//   vec3 colour = E * ft_shade_world(L, V, tangent, normal, ft_effective_height(H, texel), kd, ks);
//
// Shading (docs/FORMAT.md §12, the same in every fibertab loader): f_r (N.L) = kd/pi I_d + ks I_s,
// with (I_d, I_s) = f (N.L) per channel; times the irradiance E of a distant light it is the
// reflected radiance. kd is the albedo of the fibres' Lambertian surface, ks the specular colour.

uniform sampler2DArray ft_data;
uniform sampler2D ft_axes;
uniform int ft_dims;          // 4 or 5 axes
uniform int ft_count[5];      // samples per axis
uniform int ft_stride[5];     // cells between neighbours along each axis
uniform int ft_width;         // W: texels per row of ft_data
uniform int ft_rows;          // R: rows per layer of ft_data
uniform int ft_brdf;          // 1: the table stores f (quantity brdf); 0: I = f (N.L) (intensity)

const float FT_SQRT3 = 1.7320508075688772;
const float FT_INV_PI = 0.3183098861837907;

float ft_sample(int a, int i)
{
    return texelFetch(ft_axes, ivec2(i, a), 0).r;
}

// Largest i <= n-2 with s[i] <= x (x clamped to [s[0], s[n-1]]), and the weight t of s[i+1].
int ft_locate(int a, float x, out float t)
{
    int n = ft_count[a];
    x = clamp(x, ft_sample(a, 0), ft_sample(a, n - 1));
    int lo = 0;
    int hi = n - 1;
    while (hi - lo > 1) {               // binary search: s[lo] <= x, and x < s[hi] or hi == n-1
        int mid = (lo + hi) / 2;
        if (ft_sample(a, mid) <= x)
            lo = mid;
        else
            hi = mid;
    }
    float s0 = ft_sample(a, lo);
    float s1 = ft_sample(a, lo + 1);
    t = (x - s0) / (s1 - s0);
    return lo;
}

vec2 ft_cell(int c)
{
    int row = c / ft_width;
    return texelFetch(ft_data, ivec3(c - row * ft_width, row % ft_rows, row / ft_rows), 0).rg;
}

// (diffuse, specular) at fibre-frame angles; H is ignored by 4-D tables.
vec2 ft_lookup_angles(float theta_l, float phi_l, float theta_v, float phi_e, float H)
{
    float x[5] = float[5](theta_l, phi_l, theta_v, phi_e, H);
    int i[5];
    float t[5];
    for (int a = 0; a < ft_dims; ++a)
        i[a] = ft_locate(a, x[a], t[a]);
    vec2 acc = vec2(0.0);
    for (int corner = 0; corner < (1 << ft_dims); ++corner) {
        float w = 1.0;
        int c = 0;
        for (int a = 0; a < ft_dims; ++a) {
            int up = (corner >> a) & 1;
            w *= (up == 1) ? t[a] : 1.0 - t[a];
            c += (i[a] + up) * ft_stride[a];
        }
        acc += w * ft_cell(c);
    }
    return acc;
}

// Fibre-frame angles (theta, phi) of a unit vector w = (w.T, w.B, w.N) (MODEL.md 1.2).
vec2 ft_angles(vec3 w)
{
    return vec2(asin(clamp(w.x, -1.0, 1.0)), atan(w.y, w.z));
}

// (diffuse, specular) for unit vectors in the fibre frame; 0 below the surface (w.N <= 0).
vec2 ft_lookup(vec3 L, vec3 V, float H)
{
    if (!(L.z > 0.0) || !(V.z > 0.0))
        return vec2(0.0);
    vec2 l = ft_angles(L);
    vec2 v = ft_angles(V);
    return ft_lookup_angles(l.x, l.y, v.x, v.y, H);
}

// The fibre frame of a world-space tangent and normal: rows T, B, N (the normal is kept, the
// tangent made orthogonal to it, B = N x T). ft_tbn(t, n) * w gives w's (T, B, N) components.
mat3 ft_tbn(vec3 tangent, vec3 normal)
{
    vec3 N = normalize(normal);
    vec3 T = normalize(tangent - dot(tangent, N) * N);
    vec3 B = cross(N, T);
    return transpose(mat3(T, B, N));
}

// (diffuse, specular) for world-space unit vectors L, V at a point with fibre tangent and normal.
vec2 ft_lookup_world(vec3 L, vec3 V, vec3 tangent, vec3 normal, float H)
{
    mat3 m = ft_tbn(tangent, normal);
    return ft_lookup(m * L, m * V, H);
}

// A topology map's texel b in [0, 1] moves the height by 0.5 b - 0.25, the sum clamped to
// [0, sqrt 3] (MODEL.md 6.1). A shader cannot refuse a texel outside [0, 1] as the other loaders
// do (FORMAT.md 9): it saturates it (b < 0 acts as 0, b > 1 as 1) and takes a NaN texel as 1/2,
// no offset. An 8- or 16-bit UNORM texture holds [0, 1] only.
float ft_effective_height(float H_math, float b)
{
    float t = isnan(b) ? 0.5 : clamp(b, 0.0, 1.0);
    return clamp(H_math + 0.5 * t - 0.25, 0.0, FT_SQRT3);
}

// (I_d, I_s) = f (N.L) per channel, for unit vectors in the fibre frame (an intensity table's
// values; a brdf table's times N.L).
vec2 ft_intensities(vec3 L, vec3 V, float H)
{
    vec2 ds = ft_lookup(L, V, H);
    return ft_brdf == 1 ? ds * max(L.z, 0.0) : ds;
}

// f_r (N.L) = kd/pi I_d + ks I_s: the reflected radiance per unit irradiance (docs/FORMAT.md §12).
vec3 ft_shade(vec3 L, vec3 V, float H, vec3 kd, vec3 ks)
{
    vec2 ds = ft_intensities(L, V, H);
    return kd * (FT_INV_PI * ds.x) + ks * ds.y;
}

// ft_shade for world-space unit vectors at a point with fibre tangent and normal.
vec3 ft_shade_world(vec3 L, vec3 V, vec3 tangent, vec3 normal, float H, vec3 kd, vec3 ks)
{
    mat3 m = ft_tbn(tangent, normal);
    return ft_shade(m * L, m * V, H, kd, ks);
}
