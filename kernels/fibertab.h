/* fibertab.h: device helpers shared by the fibre models (prefix ft_).
 *
 * Each helper has a NumPy twin of the same name in fibertab/models/_ft.py; read them side by
 * side. Section numbers refer to MODEL.md. Lengths are in fibre radii (r = 1), angles in radians.
 *
 * Build options (set by fibertab/opencl.py):
 *   FT_LOBE_BLINN   0: Phong R·V lobe (default), 1: Blinn n·h lobe
 *   FT_SPEC_COS     1: multiply the lobe by n·L (reciprocal specular)
 *   FT_BRDF         1: store f = I / (N·L) instead of the intensity I
 *   FT_GL_N, FT_GL_X, FT_GL_W      Gauss–Legendre nodes and weights on [-1, 1]
 *   FT_N_BREAKS, FT_BREAKS         piece boundaries of the specular quadrature, in lobe widths
 */
#ifndef FIBERTAB_H
#define FIBERTAB_H

#ifndef FT_LOBE_BLINN
#define FT_LOBE_BLINN 0
#endif
#ifndef FT_SPEC_COS
#define FT_SPEC_COS 0
#endif
#ifndef FT_BRDF
#define FT_BRDF 0
#endif

#define FT_HALF_PI 1.57079632679489662f
#define FT_SQRT3 1.73205080756887729f
/* stands in for an infinite lobe width (exponent 0); no fast-math, but keep it finite */
#define FT_WIDE 1.0e30f

__constant float ft_gl_x[FT_GL_N] = FT_GL_X;
__constant float ft_gl_w[FT_GL_N] = FT_GL_W;
__constant float ft_breaks[FT_N_BREAKS] = FT_BREAKS;

/* Fibre-frame quantities of one (L, V) pair (1.2). */
typedef struct {
    float theta_l, phi_l, theta_v, phi_e;
    float rho_l, rho_v, l_t, v_t;
} ft_dirs;

inline ft_dirs ft_make_dirs(float theta_l, float phi_l, float theta_v, float phi_e)
{
    ft_dirs d;
    d.theta_l = theta_l;
    d.phi_l = phi_l;
    d.theta_v = theta_v;
    d.phi_e = phi_e;
    d.l_t = sincos(theta_l, &d.rho_l);
    d.v_t = sincos(theta_v, &d.rho_v);
    return d;
}

/* Per-normal specular lobe S(φ) = (1 − x(u))^n, u = φ − peak (3.5), through x = 1 − base
 * computed without cancellation: Phong x = x0 + 2A sin²u, Blinn x = x0 + 2A sin²(u/2). */
typedef struct {
    float peak;  /* φ of the maximum */
    float hsup;  /* S = 0 for |φ − peak| ≥ hsup */
    float sigma; /* Gaussian width near the peak */
    float amp;   /* A */
    float x0;    /* 1 − base at the peak */
    float n;     /* exponent */
} ft_lobe;

inline ft_lobe ft_make_lobe(const ft_dirs *d, float n)
{
    ft_lobe lb;
    lb.n = n;
#if FT_LOBE_BLINN
    /* n(φ)·h = cos θ_h' cos(φ − φ_h), h = (L + V)/|L + V| */
    float h_t = d->l_t + d->v_t;
    float h_b = d->rho_l * sin(d->phi_l) + d->rho_v * sin(d->phi_e);
    float h_n = d->rho_l * cos(d->phi_l) + d->rho_v * cos(d->phi_e);
    float h_perp = hypot(h_b, h_n);
    float h_len = sqrt(h_perp * h_perp + h_t * h_t);
    lb.amp = h_perp / h_len;
    lb.x0 = h_t * h_t / (h_len * (h_len + h_perp)); /* 1 − cos θ_h' */
    lb.peak = atan2(h_b, h_n);
    lb.hsup = FT_HALF_PI;
    lb.sigma = n > 0.0f ? rsqrt(n) : FT_WIDE;
#else
    /* R(φ)·V = cos(θ_L + θ_V) − 2 ρ_L ρ_V sin²(φ − φ*), φ* = (φ_L + φ_E)/2   (1.2) */
    lb.amp = d->rho_l * d->rho_v;
    float sh = sin(0.5f * (d->theta_l + d->theta_v));
    lb.x0 = 2.0f * sh * sh;
    lb.peak = 0.5f * (d->phi_l + d->phi_e);
    float top = 1.0f - lb.x0;
    float ratio = lb.amp > 0.0f ? top / (2.0f * lb.amp) : 0.0f;
    lb.hsup = top > 0.0f ? asin(sqrt(clamp(ratio, 0.0f, 1.0f))) : 0.0f;
    lb.sigma = (n > 0.0f && top > 0.0f) ? sqrt(top / (4.0f * n * lb.amp)) : FT_WIDE;
#endif
    return lb;
}

/* S at distance u from the peak */
inline float ft_lobe_at(const ft_lobe *lb, float u)
{
#if FT_LOBE_BLINN
    float s = sin(0.5f * u);
#else
    float s = sin(u);
#endif
    float x = fma(2.0f * lb->amp, s * s, lb->x0);
    return x < 1.0f ? exp(lb->n * log1p(-x)) : 0.0f;
}

/* Narrow the unoccluded ψ-range (l_cut, r_cut) of a point set on circle c0 by circle c1,
 * for the 2-D direction (s, c) = (sin φ_w, cos φ_w). (3.3): occluded iff
 * |Δ⊥ + sin ψ| < 1 and cos ψ < Δ∥; for circles that do not overlap this cuts one end. */
inline void ft_occlude(float2 c0, float2 c1, float s, float c, float *l_cut, float *r_cut)
{
    float2 dc = c0 - c1;
    float d_perp = dc.x * c - dc.y * s;
    float d_par = -(dc.x * s + dc.y * c);
    if (!(fabs(d_perp) < 2.0f && d_par > 0.0f))
        return;
    if (d_perp >= 0.0f) {
        float e = asin(clamp(1.0f - d_perp, -1.0f, 1.0f));
        if (d_par < 1.0f)
            e = fmin(e, -acos(d_par));
        *l_cut = fmax(*l_cut, e);
    } else {
        float st = asin(clamp(-1.0f - d_perp, -1.0f, 1.0f));
        if (d_par < 1.0f)
            st = fmax(st, acos(d_par));
        *r_cut = fmin(*r_cut, st);
    }
}

/* The φ-interval [*a, *b] of arc [lo, hi] on circle c0 that faces φ_w and is not occluded
 * by any of the n_occ circles occ[] (b ≤ a: empty). */
inline void ft_visible_arc(float2 c0, float lo, float hi, const float2 *occ, int n_occ,
                           float phi_w, float *a, float *b)
{
    float c;
    float s = sincos(phi_w, &c);
    float l_cut = -FT_HALF_PI, r_cut = FT_HALF_PI;
    for (int i = 0; i < n_occ; ++i)
        ft_occlude(c0, occ[i], s, c, &l_cut, &r_cut);
    *a = fmax(lo, phi_w + l_cut);
    *b = fmin(hi, phi_w + r_cut);
}

/* The x-interval [*a, *b] of the floor segment [x0, x1] (y = 0) whose rays along φ_w miss
 * the circles occ[]; each occluder cuts the end next to it. */
inline void ft_visible_floor(float x0, float x1, const float2 *occ, int n_occ, float phi_w,
                             float *a, float *b)
{
    float c;
    float s = sincos(phi_w, &c);
    *a = x0;
    *b = x1;
    for (int i = 0; i < n_occ; ++i) {
        float ox = occ[i].x, oy = occ[i].y;
        float lo = ox - (oy * s + 1.0f) / c;
        float hi = ox + (1.0f - oy * s) / c;
        if (s > 0.0f)
            hi = fmin(hi, ox + oy * c / s);
        else if (s < 0.0f)
            lo = fmax(lo, ox + oy * c / s);
        else if (oy <= 0.0f)
            continue;
        if (hi <= lo)
            continue;
        if (hi >= *b)
            *b = fmin(*b, lo);
        else if (lo <= *a)
            *a = fmax(*a, hi);
    }
}

/* Antiderivative of cos(φ − φ_L) cos(φ − φ_E) (3.4). */
inline float ft_F(float phi, const ft_dirs *d)
{
    return 0.5f * phi * cos(d->phi_l - d->phi_e) + 0.25f * sin(2.0f * phi - d->phi_l - d->phi_e);
}

/* F(b) − F(a) without cancelling the two O(1) values of F: with w = b − a,
 * ½ w cos(φ_L − φ_E) + ½ sin w cos(a + b − φ_L − φ_E). */
inline float ft_F_diff(float a, float b, const ft_dirs *d)
{
    float w = b - a;
    return 0.5f * (w * cos(d->phi_l - d->phi_e) + sin(w) * cos((a - d->phi_l) + (b - d->phi_e)));
}

/* The specular integrand S(φ) cos(φ − φ_E) [ρ_L cos(φ − φ_L)] at φ = peak + u. */
inline float ft_spec_integrand(const ft_lobe *lb, const ft_dirs *d, float u, float phi)
{
    float g = ft_lobe_at(lb, u) * cos(phi - d->phi_e);
#if FT_SPEC_COS
    g *= d->rho_l * cos(phi - d->phi_l);
#endif
    return g;
}

/* ∫ over one side of the peak, u ∈ [u0, u1] from it, in pieces cut at ft_breaks·σ. */
inline float ft_spec_side(const ft_lobe *lb, const ft_dirs *d, float sign, float u0, float u1)
{
    float total = 0.0f;
    float lo = u0;
    for (int k = 1; k <= FT_N_BREAKS; ++k) {
        float hi = k < FT_N_BREAKS ? clamp(ft_breaks[k] * lb->sigma, u0, u1) : u1;
        float hl = 0.5f * (hi - lo);
        if (hl > 0.0f) {
            float mid = 0.5f * (hi + lo);
            float sum = 0.0f;
            for (int j = 0; j < FT_GL_N; ++j) {
                float u = fma(hl, ft_gl_x[j], mid);
                sum += ft_gl_w[j] * ft_spec_integrand(lb, d, u, fma(sign, u, lb->peak));
            }
            total += hl * sum;
        }
        lo = fmax(lo, hi);
    }
    return total;
}

/* ∫_a^b S(φ) cos(φ − φ_E) [ρ_L cos(φ − φ_L)] dφ (3.6), split at the peak. */
inline float ft_spec_integral(const ft_lobe *lb, const ft_dirs *d, float a, float b)
{
    a = fmax(a, lb->peak - lb->hsup);
    b = fmin(b, lb->peak + lb->hsup);
    if (!(b > a))
        return 0.0f;
    float total = 0.0f;
    if (b > lb->peak)
        total += ft_spec_side(lb, d, 1.0f, fmax(a, lb->peak) - lb->peak, b - lb->peak);
    if (a < lb->peak)
        total += ft_spec_side(lb, d, -1.0f, lb->peak - fmin(b, lb->peak), lb->peak - a);
    return total;
}

/* Add one arc's diffuse J and specular integral over its visible-and-lit interval. */
inline void ft_arc_terms(float2 c0, float lo, float hi, const float2 *occ, int n_occ,
                         const ft_dirs *d, const ft_lobe *lb, float *J, float *S)
{
    float av, bv, al, bl;
    ft_visible_arc(c0, lo, hi, occ, n_occ, d->phi_e, &av, &bv);
    ft_visible_arc(c0, lo, hi, occ, n_occ, d->phi_l, &al, &bl);
    float a = fmax(av, al), b = fmin(bv, bl);
    if (b > a) {
        *J += ft_F_diff(a, b, d);
        *S += ft_spec_integral(lb, d, a, b);
    }
}

#endif /* FIBERTAB_H */
