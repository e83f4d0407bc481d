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
// Factored tables (docs/FORMAT.md 13) are uploaded by the same fibertab.gl.upload() as
//   ft_D     sampler3D, R32F: texel (i_phi_e, i_phi_l, i_H) = D, trilinearly filtered;
//   ft_G     sampler3D, R32F: texel (i_phi_e, i_phi_l, i_H * n_r + j) = Ghat(r_j), trilinearly
//            filtered in (phi_e, phi_l, r), the two heights around H by two fetches and a mix;
// and the ft_f* uniforms: every axis maps to its texel coordinate in closed form (no search).
// The kind is the uniform ft_kind (0 dense, 1 factored), set by bind(); a shader compiled with
// "#define FT_FACTORED 1" (or 0) before this file has it as a constant and only that code path
// (fibertab.gl.glsl_source(kind) and expand_includes(source, kind) write that line).
// Hardware filtering interpolates with the GPU's sub-texel weight precision (8 bits on many
// GPUs): a factored lookup then errs by up to 1/256 of the step between neighbouring texels
// along each axis (docs/FORMAT.md 13.4), where the dense path's own arithmetic is float32.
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
uniform float ft_first[5];    // each axis' first and last sample (the clamp)
uniform float ft_last[5];

#ifdef FT_FACTORED
const int ft_kind = FT_FACTORED;
#else
uniform int ft_kind;          // 0: a dense table (ft_data, ft_axes); 1: a factored one (ft_D, ft_G)
#endif
uniform sampler3D ft_D;
uniform sampler3D ft_G;
uniform ivec4 ft_fwarp;       // per axis (phi_l, phi_e, H, r): w(x) = 0: x, 1: acos(-2x/pi), 2: sqrt(x)
uniform vec4 ft_fw0;          // w(s_0) per axis
uniform vec4 ft_fscale;       // (n - 1) / (w(s_{n-1}) - w(s_0)) per axis (0 for a missing H axis)
uniform ivec4 ft_fcount;      // samples per axis (1 for a missing H axis)
uniform vec4 ft_fpow;         // a, b, n, kappa of I_d = rho_L^a D, I_s = c^n rho_L^b Ghat / sqrt(1 + kappa r)
uniform vec2 ft_fphi_l;       // the phi_l axis' outermost samples (a brdf table's N.L')
// glsl_source(table) of a factored table also fixes what varies least between tables: the warps,
// the powers a and b, and the quantity (FT_WARPS, FT_POW_D, FT_POW_S, FT_BRDF)
#ifdef FT_WARPS
const int ft_kwarp[4] = FT_WARPS;
#define FT_WARP_OF(a) ft_kwarp[a]
#else
#define FT_WARP_OF(a) ft_fwarp[a]
#endif
#ifdef FT_POW_D
#define FT_A FT_POW_D
#define FT_B FT_POW_S
#define FT_IS_BRDF (FT_BRDF == 1)
#else
#define FT_A ft_fpow.x
#define FT_B ft_fpow.y
#define FT_IS_BRDF (ft_brdf == 1)
#endif
uniform float ft_fcut;        // I_s is taken as 0 where c <= ft_fcut: there c^n max(Ghat) <= 2^-24 of the specular peak

const float FT_SQRT3 = 1.7320508075688772;
const float FT_INV_PI = 0.3183098861837907;

float ft_sample(int a, int i)
{
    return texelFetch(ft_axes, ivec2(i, a), 0).r;
}

// Largest i <= n-2 with s[i] <= x (x clamped to [s[0], s[n-1]]), and the weight t of s[i+1]:
// the ends come from uniforms and the search keeps the samples it fetched, one fetch a step.
int ft_locate(int a, float x, out float t)
{
    int n = ft_count[a];
    float s_lo = ft_first[a];
    float s_hi = ft_last[a];
    x = clamp(x, s_lo, s_hi);
    int lo = 0;
    int hi = n - 1;
    while (hi - lo > 1) {  // binary search: s[lo] <= x, and x < s[hi] or hi == n-1
        int mid = (lo + hi) / 2;
        float s_mid = ft_sample(a, mid);
        if (s_mid <= x) {
            lo = mid;
            s_lo = s_mid;
        } else {
            hi = mid;
            s_hi = s_mid;
        }
    }
    t = (x - s_lo) / (s_hi - s_lo);
    return lo;
}

vec2 ft_cell(int c)
{
    int row = c / ft_width;
    return texelFetch(ft_data, ivec3(c - row * ft_width, row % ft_rows, row / ft_rows), 0).rg;
}

// w(x) of a factored axis' sampling (docs/FORMAT.md 13.3).
float ft_warp(int code, float x)
{
    if (code == 1)
        return acos(clamp(-x * (2.0 * FT_INV_PI), -1.0, 1.0));
    if (code == 2)
        return sqrt(max(x, 0.0));
    return x;
}

// The continuous sample index u in [0, n - 1] of x on factored axis a, in closed form.
float ft_index(int a, float x)
{
    return clamp((ft_warp(FT_WARP_OF(a), x) - ft_fw0[a]) * ft_fscale[a], 0.0, float(ft_fcount[a] - 1));
}

// A factored table's (diffuse, specular) from the angles' cosines and sines: rho = cos theta,
// st = sin theta, phi (docs/FORMAT.md 13.4). Every branch but c > 0 is on a uniform.
vec2 ft_factored(float rho_l, float st_l, float phi_l, float rho_v, float st_v, float phi_e, float H)
{
    float ul = ft_index(0, phi_l);
    float ue = ft_index(1, phi_e);
    float uh = ft_index(2, H);
    vec3 n = vec3(ft_fcount.yx, ft_fcount.z);
    // level 0 given: no derivatives to take (the textures have no mipmaps)
    float d = textureLod(ft_D, (vec3(ue, ul, uh) + 0.5) / n, 0.0).r;
    float c = rho_l * rho_v - st_l * st_v;   // cos(theta_l + theta_v)
    float i_d = d;
    if (FT_A != 1.0)
        i_d *= FT_A == 0.0 ? 1.0 : pow(rho_l, FT_A);
    else
        i_d *= rho_l;
    float i_s = 0.0;
    if (c > ft_fcut) {
        float r = 2.0 * rho_l * rho_v / c;
        int n_r = ft_fcount.w;
        // 2^-12 texel off the slab's end planes: the coordinate's float32 rounding (at most
        // depth * 2^-24 <= 1.2e-4 texel for the 2048 planes GL guarantees) never reaches into the
        // neighbouring height's slab
        float ur = clamp(ft_index(3, r), 1.0 / 4096.0, float(n_r - 1) - 1.0 / 4096.0);
        float k = min(floor(uh), max(n.z - 2.0, 0.0));
        float depth = n.z * float(n_r);
        vec2 xy = (vec2(ue, ul) + 0.5) / n.xy;
        float g = textureLod(ft_G, vec3(xy, (k * float(n_r) + ur + 0.5) / depth), 0.0).r;
        if (ft_fcount.z > 1) {
            float g1 = textureLod(ft_G, vec3(xy, ((k + 1.0) * float(n_r) + ur + 0.5) / depth), 0.0).r;
            g = mix(g, g1, uh - k);
        }
        if (FT_B != 0.0)
            g *= pow(rho_l, FT_B);
        i_s = pow(c, ft_fpow.z) * g * inversesqrt(1.0 + ft_fpow.w * r);
    }
    vec2 ds = vec2(i_d, i_s);
    if (FT_IS_BRDF) {  // divided by N.L' (theta_l' clamped to pi/2 - 0.001, phi_l' to the axis)
        float rho = max(rho_l, 0.0009999998333333417);
        ds /= rho * cos(clamp(phi_l, ft_fphi_l.x, ft_fphi_l.y));
    }
    return ds;
}

// A factored table's (diffuse, specular) at fibre-frame angles.
vec2 ft_factored_angles(float theta_l, float phi_l, float theta_v, float phi_e, float H)
{
    return ft_factored(max(cos(theta_l), 0.0), sin(theta_l), phi_l, max(cos(theta_v), 0.0), sin(theta_v), phi_e, H);
}

// A dense table's (diffuse, specular) at fibre-frame angles.
vec2 ft_dense_angles(float theta_l, float phi_l, float theta_v, float phi_e, float H)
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

// (diffuse, specular) at fibre-frame angles, for either kind; H is ignored by 4-D tables.
vec2 ft_lookup_angles(float theta_l, float phi_l, float theta_v, float phi_e, float H)
{
    vec2 ds;
    if (ft_kind == 1)  // if/else, no early return: a GL that runs both sides masked skips the one not taken
        ds = ft_factored_angles(theta_l, phi_l, theta_v, phi_e, H);
    else
        ds = ft_dense_angles(theta_l, phi_l, theta_v, phi_e, H);
    return ds;
}

// Fibre-frame angles (theta, phi) of a unit vector w = (w.T, w.B, w.N) (MODEL.md 1.2).
vec2 ft_angles(vec3 w)
{
    return vec2(asin(clamp(w.x, -1.0, 1.0)), atan(w.y, w.z));
}

// (diffuse, specular) for unit vectors in the fibre frame; 0 below the surface (w.N <= 0).
vec2 ft_lookup(vec3 L, vec3 V, float H)
{
    vec2 ds = vec2(0.0);
    if (L.z > 0.0 && V.z > 0.0) {
        if (ft_kind == 1) {  // no inverse trigonometry for theta: its cosine and sine are enough
            float sl = clamp(L.x, -1.0, 1.0);
            float sv = clamp(V.x, -1.0, 1.0);
            ds = ft_factored(sqrt(1.0 - sl * sl), sl, atan(L.y, L.z), sqrt(1.0 - sv * sv), sv, atan(V.y, V.z), H);
        } else {
            vec2 l = ft_angles(L);
            vec2 v = ft_angles(V);
            ds = ft_dense_angles(l.x, l.y, v.x, v.y, H);
        }
    }
    return ds;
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
