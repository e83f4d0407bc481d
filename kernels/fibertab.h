/* fibertab.h: device helpers shared by the fibre models (prefix ft_).
 *
 * Each helper has a NumPy twin of the same name in fibertab/models/_ft.py; read them side by
 * side. Section numbers refer to MODEL.md. Lengths are in fibre radii (r = 1), angles in radians.
 *
 * Every helper works on ft_f, a vector of FT_W floats: one work item evaluates FT_W table cells
 * in SIMD lanes (PoCL turns floatN arithmetic and built-ins into wide SIMD; GPUs use FT_W = 1).
 * Conditions are therefore masks and select(), never branches on per-lane values.
 *
 * Build options (fibertab/tabulate/build.py program_defines; none depends on a parameter value,
 * so one build per model, kernel kind and device serves every exponent and option):
 *   FT_W            lanes per work item: 1, 2, 4, 8 or 16
 *   FT_FAST         the fast tabulation kernels (ft_tab.h): powers without libm
 *   FT_A_*          slots of the run-time argument block (below), FT_A_LEN floats
 *   FT_Q_CAP, FT_B_CAP   capacity of the block's quadrature rule: nodes, piece boundaries
 *   FT_EXP2_N/_C, FT_LOG2_N/_C, FT_LOG1P_N   the fixed polynomials of ft_powx
 *
 * Run-time arguments: every kernel takes `__constant const float *args`, FT_A_LEN floats that
 * fibertab/tabulate/build.py kernel_args fills from the model's parameters (the exponent n,
 * p0, p1, the lobe, n·L, the quantity, the power's constants, the quadrature rule), read once
 * into an ft_args per work item.
 */
#ifndef FIBERTAB_H
#define FIBERTAB_H

#ifndef FT_W
#define FT_W 1
#endif

/* PoCL's CPU compiler (as pip ships it) inlines neither the helpers nor its own built-ins
 * (fmax, vload16, select, ... are calls that spill every vector to the stack), so the helpers
 * are forced inline, and the fast kernels' inner loops use the operators below instead of
 * built-ins. FT_PLAIN_INLINE=1 restores plain `inline` (bench/bench_speed.py measures both). */
#ifndef FT_PLAIN_INLINE
#define FT_PLAIN_INLINE 0
#endif
#if FT_PLAIN_INLINE
#define FT_INLINE inline
#else
#define FT_INLINE __attribute__((always_inline)) inline
#endif

#define FT_CAT2(a, b) a##b
#define FT_CAT(a, b) FT_CAT2(a, b)
#if FT_W == 1
typedef float ft_f;
typedef int ft_i;
typedef float ft_fu;
#define ft_load(p) (*(p))
#define ft_store(v, p) (*(p) = (v))
#else
typedef FT_CAT(float, FT_W) ft_f;
typedef FT_CAT(int, FT_W) ft_i;
/* the same vector with the alignment of a float: loads and stores at any float address */
typedef float ft_fu __attribute__((ext_vector_type(FT_W), aligned(4)));
#define ft_load(p) FT_CAT(vload, FT_W)(0, p)
#define ft_store(v, p) FT_CAT(vstore, FT_W)(v, 0, p)
#endif
/* loads and stores of FT_W floats in the global address space, without built-ins */
#define ft_loadg(p) (*(__global const ft_fu *)(p))
#define ft_storeg(v, p) (*(__global ft_fu *)(p) = (v))
/* max and min of a vector and a vector or scalar, without built-ins */
#define ft_vmax(a, b) ((a) > (b) ? (a) : (ft_f)(b))
#define ft_vmin(a, b) ((a) < (b) ? (a) : (ft_f)(b))

/* a·b + c. Not the fma() built-in: PoCL implements it for vectors far slower (22 vs 206
 * GFLOP/s for float16 here, bench/bench_speed.py) than the FMA instructions that the compiler
 * contracts a·b + c into (OpenCL C contracts by default). */
#define ft_fma(a, b, c) ((a) * (b) + (c))

#define FT_HALF_PI 1.57079632679489662f
#define FT_SQRT3 1.73205080756887729f
/* stands in for an infinite lobe width (exponent 0); no fast-math, but keep it finite */
#define FT_WIDE 1.0e30f

/* The run-time arguments of a program, from the block `args` (slots FT_A_*): the model's
 * parameters, the options that were build options before 0.3, and the derived constants. */
typedef struct {
    float n, p0, p1;  /* exponent, the model's two parameters */
    int blinn;        /* 1: Blinn n·h lobe, 0: Phong R·V */
    int spec_cos;     /* 1: the lobe times n·L (reciprocal specular) */
    int brdf;         /* 1: store f = I / (N·L) instead of the intensity I */
    int mode;         /* ft_powx: 0 squaring (switch), 1 log2/exp2, 2 log1p, 3 squaring (loop);
                       * a constant of the fast kernels' entries (ft_tab.h), so the others fold away */
    int n_int;        /* n, when mode 0 */
    float b_min;      /* bases below count as 0 (mode 0) */
    float x_cut;      /* (1 − x)^n = 0 from x ≥ x_cut on (mode 2) */
    int log1p_n;      /* terms of log2(1 − x)/x (mode 2), at most FT_LOG1P_N */
    __constant const float *log1p_c; /* its coefficients, lowest first */
    int q_n, q_nb;    /* Gauss–Legendre nodes per piece, piece boundaries */
    __constant const float *q_x, *q_w, *q_b; /* the nodes, weights and boundaries (in σ) */
    int shared;       /* ft_tab.h: 1 shared nodes per triple, 0 per-cell quadrature */
    float w0;         /* ft_tab.h: the first piece's width of the shared nodes */
    int k_max;        /* ft_tab.h: node slots per triple */
} ft_args;

FT_INLINE ft_args ft_unpack(__constant const float *args)
{
    ft_args a;
    a.n = args[FT_A_N];
    a.p0 = args[FT_A_P0];
    a.p1 = args[FT_A_P1];
    a.blinn = (int)args[FT_A_BLINN];
    a.spec_cos = (int)args[FT_A_SPEC_COS];
    a.brdf = (int)args[FT_A_BRDF];
    a.mode = (int)args[FT_A_MODE];
    a.n_int = (int)args[FT_A_N_INT];
    a.b_min = args[FT_A_B_MIN];
    a.x_cut = args[FT_A_X_CUT];
    a.log1p_n = (int)args[FT_A_LOG1P_N];
    a.log1p_c = args + FT_A_LOG1P_C;
    a.q_n = (int)args[FT_A_Q_N];
    a.q_nb = (int)args[FT_A_Q_NB];
    a.q_x = args + FT_A_Q_X;
    a.q_w = args + FT_A_Q_W;
    a.q_b = args + FT_A_Q_B;
    a.shared = (int)args[FT_A_SHARED];
    a.w0 = args[FT_A_W0];
    a.k_max = (int)args[FT_A_K_MAX];
    return a;
}

/* ft_powx(a, x) = (1 − x)^n without libm (the fast tabulation kernels, ft_tab.h, build with
 * FT_FAST; the direct kernels keep exp(n log1p(−x))). */
#ifdef FT_FAST
#if FT_W == 1
#define ft_as_i(x) as_int(x)
#define ft_as_f(x) as_float(x)
#define ft_cvt_i(x) ((int)(x))
#define ft_cvt_f(x) ((float)(x))
#else
#define ft_as_i(x) FT_CAT(as_int, FT_W)(x)
#define ft_as_f(x) FT_CAT(as_float, FT_W)(x)
#define ft_cvt_i(x) __builtin_convertvector((x), ft_i)
#define ft_cvt_f(x) __builtin_convertvector((x), ft_f)
#endif

/* (1 − x)^n for x ≥ 0 (0 where x ≥ 1), in one of three ways chosen on the host (a->mode,
 * a constant of each kernel entry, so that the other two fold away):
 *   0, integer n ≤ 128: repeated squaring of 1 − x, through a switch on the run-time n to
 *                       the unrolled code of each constant n (what 0.2.0 built per exponent);
 *                       rounding 1 − x costs n·3e-8 relative;
 *   2, n > 128:         2^(n x Q(x)), Q(x) = log2(1 − x)/x fitted on [0, x_cut] (the host fits
 *                       it per n, FT_LOG1P_N coefficients), exact in x where 1 − x would
 *                       round; 0 beyond x_cut = 24/n (S < e^−24);
 *   1, real n ≤ 128:    2^(n log2(1 − x)), log2 through the float's exponent and a fitted
 *                       polynomial of its mantissa (fixed for every n);
 *   3, integer n ≤ 128: mode 0 by a run-time loop over n's bits (the per-cell kernels). */
__constant float ft_exp2_c[FT_EXP2_N] = FT_EXP2_C;
__constant float ft_log2_c[FT_LOG2_N] = FT_LOG2_C;

/* 2^y for y ≤ 0; 0 below −100 (operators only: see FT_INLINE) */
FT_INLINE ft_f ft_exp2_neg(ft_f y)
{
    ft_f yc = ft_vmax(y, -126.0f);
    ft_f k = (yc + 12582912.0f) - 12582912.0f; /* round to nearest: 1.5·2^23 */
    ft_f f = yc - k;                           /* |f| ≤ ½ */
    ft_f r = (ft_f)ft_exp2_c[FT_EXP2_N - 1];
    for (int i = FT_EXP2_N - 2; i >= 0; --i)
        r = ft_fma(r, f, ft_exp2_c[i]);
    ft_i e = (ft_cvt_i(k) + 127) << 23;
    return y < -100.0f ? (ft_f)0.0f : r * ft_as_f(e); /* no denormals (see b_min) */
}

/* Q(x) of degree k − 1 (k a literal below): Horner's scheme over the argument block's terms */
FT_INLINE ft_f ft_log1p_q(const ft_args *a, ft_f x, const int k)
{
    ft_f q = (ft_f)a->log1p_c[k - 1];
#pragma unroll
    for (int i = k - 2; i >= 0; --i)
        q = ft_fma(q, x, a->log1p_c[i]);
    return q;
}

FT_INLINE ft_f ft_pow_big(const ft_args *a, ft_f x)
{
    /* the fit's own number of terms (fewer for larger n), through a switch to each constant
     * count as ft_pow_int does */
    ft_f q;
    switch (a->log1p_n) {
    case 1: q = ft_log1p_q(a, x, 1); break;
    case 2: q = ft_log1p_q(a, x, 2); break;
    case 3: q = ft_log1p_q(a, x, 3); break;
    case 4: q = ft_log1p_q(a, x, 4); break;
    case 5: q = ft_log1p_q(a, x, 5); break;
    case 6: q = ft_log1p_q(a, x, 6); break;
    case 7: q = ft_log1p_q(a, x, 7); break;
    default: q = ft_log1p_q(a, x, FT_LOG1P_N); break;
    }
    return x >= a->x_cut ? (ft_f)0.0f : ft_exp2_neg(a->n * x * q);
}

/* q^k for a constant k ≤ 255 (k is a literal at every call below): repeated squaring, whose bit
 * tests fold away and whose squarings past k's top bit are dead code */
FT_INLINE ft_f ft_pow_k(ft_f q, const int k)
{
    ft_f p = (ft_f)1.0f;
#pragma unroll
    for (int i = 0; i < 8; ++i) {
        if ((k >> i) & 1)
            p *= q;
        q *= q;
    }
    return p;
}

#define FT_POW_CASE(k) case k: return ft_pow_k(q, k);
#define FT_POW_CASE8(k) FT_POW_CASE(k) FT_POW_CASE(k + 1) FT_POW_CASE(k + 2) FT_POW_CASE(k + 3) \
    FT_POW_CASE(k + 4) FT_POW_CASE(k + 5) FT_POW_CASE(k + 6) FT_POW_CASE(k + 7)
#define FT_POW_CASE64(k) FT_POW_CASE8(k) FT_POW_CASE8(k + 8) FT_POW_CASE8(k + 16) FT_POW_CASE8(k + 24) \
    FT_POW_CASE8(k + 32) FT_POW_CASE8(k + 40) FT_POW_CASE8(k + 48) FT_POW_CASE8(k + 56)

FT_INLINE ft_f ft_pow_int(const ft_args *a, ft_f x)
{
    /* bases below b_min = 2^(−100/n) count as 0: their powers (< 1e−30) would otherwise end in
     * denormals, which cost x86 cores a hundred cycles or more each */
    ft_f q = 1.0f - x;
    q = q > a->b_min ? q : (ft_f)0.0f;
    /* n is a run-time value: one jump (the same every time, so predicted) to the code of its
     * constant case, 0 ≤ n ≤ 128 */
    switch (a->n_int) {
        FT_POW_CASE64(0)
        FT_POW_CASE64(64)
        FT_POW_CASE(128)
    }
    return (ft_f)0.0f;
}

/* The same by a run-time loop over n's bits, lowest first as ft_pow_k (and as 0.2.0's builds
 * did, so the values are the same): small code, for the per-cell kernels, where the power is a
 * small part of each node's work and the switch would be copied into every inlined lobe
 * evaluation. */
FT_INLINE ft_f ft_pow_loop(const ft_args *a, ft_f x)
{
    int n = a->n_int;
    ft_f q = 1.0f - x;
    q = q > a->b_min ? q : (ft_f)0.0f;
    ft_f p = (ft_f)1.0f;
    for (; n > 0; n >>= 1) {
        if (n & 1)
            p *= q;
        q *= q;
    }
    return p;
}

FT_INLINE ft_f ft_pow_real(const ft_args *a, ft_f x)
{
    ft_f b = ft_vmax(1.0f - x, 0.0f);
    /* b = m · 2^e, m ∈ [√½, √2); log2 m = u · P(u), u = m − 1 */
    ft_i bits = ft_as_i(b);
    ft_i e = ((bits >> 23) & 0xff) - 127;
    ft_f m = ft_as_f((bits & 0x007fffff) | 0x3f800000);
    ft_i big = m > 1.41421356f;
    m = big ? 0.5f * m : m;
    e = big ? e + 1 : e;
    ft_f u = m - 1.0f;
    ft_f poly = (ft_f)ft_log2_c[FT_LOG2_N - 1];
    for (int i = FT_LOG2_N - 2; i >= 0; --i)
        poly = ft_fma(poly, u, ft_log2_c[i]);
    ft_f y = a->n * ft_fma(u, poly, ft_cvt_f(e));
    return b < 1.0e-30f ? (ft_f)0.0f : ft_exp2_neg(y);
}

FT_INLINE ft_f ft_powx(const ft_args *a, ft_f x)
{
    if (a->mode == 0)
        return ft_pow_int(a, x);
    if (a->mode == 1)
        return ft_pow_real(a, x);
    if (a->mode == 2)
        return ft_pow_big(a, x);
    return ft_pow_loop(a, x);
}

#endif /* FT_FAST */

/* Fibre-frame quantities of one (L, V) pair (1.2). */
typedef struct {
    ft_f theta_l, phi_l, theta_v, phi_e;
    ft_f rho_l, rho_v, l_t, v_t;
} ft_dirs;

FT_INLINE ft_dirs ft_make_dirs(ft_f theta_l, ft_f phi_l, ft_f theta_v, ft_f phi_e)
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
    ft_f peak;  /* φ of the maximum */
    ft_f hsup;  /* S = 0 for |φ − peak| ≥ hsup */
    ft_f sigma; /* Gaussian width near the peak */
    ft_f amp;   /* A */
    ft_f x0;    /* 1 − base at the peak */
    ft_f ce_c, ce_s, cl_c, cl_s; /* cos, sin of (peak − φ_E) and of (peak − φ_L) */
    const ft_args *a; /* the exponent, the lobe, n·L, the quadrature rule */
} ft_lobe;

FT_INLINE ft_lobe ft_make_lobe(const ft_dirs *d, const ft_args *a)
{
    ft_lobe lb;
    const float n = a->n;
    lb.a = a;
    if (a->blinn) {
    /* n(φ)·h = cos θ_h' cos(φ − φ_h), h = (L + V)/|L + V| */
    ft_f h_t = d->l_t + d->v_t;
    ft_f h_b = d->rho_l * sin(d->phi_l) + d->rho_v * sin(d->phi_e);
    ft_f h_n = d->rho_l * cos(d->phi_l) + d->rho_v * cos(d->phi_e);
    ft_f h_perp = hypot(h_b, h_n);
    ft_f h_len = sqrt(h_perp * h_perp + h_t * h_t);
    lb.amp = h_perp / h_len;
    lb.x0 = h_t * h_t / (h_len * (h_len + h_perp)); /* 1 − cos θ_h' */
    lb.peak = atan2(h_b, h_n);
    lb.hsup = FT_HALF_PI;
    lb.sigma = n > 0.0f ? rsqrt(n) : FT_WIDE;
    } else {
    /* R(φ)·V = cos(θ_L + θ_V) − 2 ρ_L ρ_V sin²(φ − φ*), φ* = (φ_L + φ_E)/2   (1.2) */
    lb.amp = d->rho_l * d->rho_v;
    ft_f sh = sin(0.5f * (d->theta_l + d->theta_v));
    lb.x0 = 2.0f * sh * sh;
    lb.peak = 0.5f * (d->phi_l + d->phi_e);
    ft_f top = 1.0f - lb.x0;
    ft_f ratio = select((ft_f)0.0f, top / (2.0f * lb.amp), lb.amp > 0.0f);
    lb.hsup = select((ft_f)0.0f, asin(sqrt(clamp(ratio, 0.0f, 1.0f))), top > 0.0f);
    lb.sigma = n > 0.0f ? select((ft_f)FT_WIDE, sqrt(top / (4.0f * n * lb.amp)), top > 0.0f)
                        : (ft_f)FT_WIDE;
    }
    lb.ce_s = sincos(lb.peak - d->phi_e, &lb.ce_c);
    lb.cl_s = sincos(lb.peak - d->phi_l, &lb.cl_c);
    return lb;
}

/* S from sin u and cos u, u = φ − peak */
FT_INLINE ft_f ft_lobe_sc(const ft_lobe *lb, ft_f su, ft_f cu)
{
    ft_f s2 = su * su;
    if (lb->a->blinn)
        s2 = s2 / (2.0f * (1.0f + cu)); /* sin²(u/2), without cancellation */
    ft_f x = ft_fma(2.0f * lb->amp, s2, lb->x0);
#ifdef FT_FAST
    ft_f S = ft_powx(lb->a, x);
#else
    ft_f S = exp(lb->a->n * log1p(-fmin(x, 0.99999994f)));
#endif
    return select((ft_f)0.0f, S, x < 1.0f);
}

/* S at distance u from the peak */
FT_INLINE ft_f ft_lobe_at(const ft_lobe *lb, ft_f u)
{
    ft_f cu;
    ft_f su = sincos(u, &cu);
    return ft_lobe_sc(lb, su, cu);
}

/* Narrow the unoccluded ψ-range (l_cut, r_cut) of a point set on circle c0 by circle c1,
 * for the 2-D direction (s, c) = (sin φ_w, cos φ_w). (3.3): occluded iff
 * |Δ⊥ + sin ψ| < 1 and cos ψ < Δ∥; for circles that do not overlap this cuts one end:
 * from the left when Δ⊥ ≥ 0, from the right when Δ⊥ < 0. */
FT_INLINE void ft_occlude(ft_f c0x, ft_f c0y, ft_f c1x, ft_f c1y, ft_f s, ft_f c,
                       ft_f *l_cut, ft_f *r_cut)
{
    ft_f dx = c0x - c1x, dy = c0y - c1y;
    ft_f d_perp = dx * c - dy * s;
    ft_f d_par = -(dx * s + dy * c);
    ft_i active = fabs(d_perp) < 2.0f && d_par > 0.0f;
    ft_i left = d_perp >= 0.0f;
    ft_f c_par = acos(clamp(d_par, -1.0f, 1.0f));
    /* Δ⊥ ≥ 0: occluded ψ ∈ (−π/2, min(asin(1 − Δ⊥), −acos Δ∥)); Δ⊥ < 0: the mirror image.
     * asin(±(1 − |Δ⊥|)) = ±(π/2 − 2 asin √(|Δ⊥|/2)): no rounding of 1 − |Δ⊥| near ±1, where
     * asin is steep (a grazing ray over a neighbour's top has |Δ⊥| ≈ 2 cos φ_w ≈ 0). */
    ft_f t_abs = FT_HALF_PI - 2.0f * asin(sqrt(clamp(0.5f * fabs(d_perp), 0.0f, 1.0f)));
    ft_f t = select(-t_abs, t_abs, left);
    ft_i near = d_par < 1.0f;
    ft_f e = select(t, fmin(t, -c_par), near);
    ft_f st = select(t, fmax(t, c_par), near);
    *l_cut = select(*l_cut, fmax(*l_cut, e), active && left);
    *r_cut = select(*r_cut, fmin(*r_cut, st), active && !left);
}

/* The φ-interval [*a, *b] of arc [lo, hi] on circle (cx, cy) that faces φ_w and is not
 * occluded by any of the n_occ circles (ox[i], oy[i]); b ≤ a: empty. */
FT_INLINE void ft_visible_arc(ft_f cx, ft_f cy, ft_f lo, ft_f hi, const ft_f *ox, const ft_f *oy,
                           int n_occ, ft_f phi_w, ft_f *a, ft_f *b)
{
    ft_f c;
    ft_f s = sincos(phi_w, &c);
    ft_f l_cut = -FT_HALF_PI, r_cut = FT_HALF_PI;
    for (int i = 0; i < n_occ; ++i)
        ft_occlude(cx, cy, ox[i], oy[i], s, c, &l_cut, &r_cut);
    *a = fmax(lo, phi_w + l_cut);
    *b = fmin(hi, phi_w + r_cut);
}

/* The x-interval [*a, *b] of the floor segment [x0, x1] (y = 0) whose rays along φ_w miss
 * the circles (ox[i], oy[i]); each occluder cuts the end next to it. */
FT_INLINE void ft_visible_floor(ft_f x0, ft_f x1, const ft_f *ox, const ft_f *oy, int n_occ,
                             ft_f phi_w, ft_f *a, ft_f *b)
{
    ft_f c;
    ft_f s = sincos(phi_w, &c);
    *a = x0;
    *b = x1;
    for (int i = 0; i < n_occ; ++i) {
        ft_f lo = ox[i] - (oy[i] * s + 1.0f) / c;
        ft_f hi = ox[i] + (1.0f - oy[i] * s) / c;
        ft_f ahead = ox[i] + oy[i] * c / s;
        hi = select(hi, fmin(hi, ahead), s > 0.0f);
        lo = select(lo, fmax(lo, ahead), s < 0.0f);
        ft_i empty = hi <= lo;
        /* a vertical ray passes a circle centred at or below the floor */
        empty = empty || (oy[i] <= 0.0f && s == 0.0f);
        ft_i cut_right = !empty && hi >= *b;
        ft_i cut_left = !empty && !cut_right && lo <= *a;
        *b = select(*b, fmin(*b, lo), cut_right);
        *a = select(*a, fmax(*a, hi), cut_left);
    }
}

/* F(b) − F(a) of the antiderivative F of cos(φ − φ_L) cos(φ − φ_E) (3.4), without cancelling
 * the two O(1) values: with w = b − a, ½ w cos(φ_L − φ_E) + ½ sin w cos(a + b − φ_L − φ_E). */
FT_INLINE ft_f ft_F_diff(ft_f a, ft_f b, const ft_dirs *d)
{
    ft_f w = b - a;
    return 0.5f * (w * cos(d->phi_l - d->phi_e) + sin(w) * cos((a - d->phi_l) + (b - d->phi_e)));
}

/* sin u and cos u for |u| ≤ π/2 (the quadrature nodes never lie further from the peak):
 * Taylor polynomials to u¹¹ and u¹², whose first omitted terms are below 6e-8 there. Cheaper
 * than the sincos() built-in, which reduces any argument first. */
FT_INLINE ft_f ft_sincos_small(ft_f u, ft_f *c)
{
    ft_f u2 = u * u;
    *c = ft_fma(u2, ft_fma(u2, ft_fma(u2, ft_fma(u2, ft_fma(u2, ft_fma(u2, 2.08767570e-9f, -2.75573192e-7f),
                 2.48015873e-5f), -1.38888889e-3f), 4.16666667e-2f), -0.5f), 1.0f);
    return u * ft_fma(u2, ft_fma(u2, ft_fma(u2, ft_fma(u2, ft_fma(u2, -2.50521084e-8f, 2.75573192e-6f),
                 -1.98412698e-4f), 8.33333333e-3f), -1.66666667e-1f), 1.0f);
}

/* The specular integrand S(φ) cos(φ − φ_E) [ρ_L cos(φ − φ_L)] at φ = peak + sign·u. */
FT_INLINE ft_f ft_spec_integrand(const ft_lobe *lb, const ft_dirs *d, ft_f u, float sign)
{
    ft_f cu;
    ft_f su = ft_sincos_small(u, &cu);
    ft_f g = ft_lobe_sc(lb, su, cu);
    g *= lb->ce_c * cu - sign * lb->ce_s * su;
    if (lb->a->spec_cos)
        g *= d->rho_l * (lb->cl_c * cu - sign * lb->cl_s * su);
    return g;
}

/* ∫ over one side of the peak, u ∈ [u0, u1] from it, in pieces cut at the rule's boundaries
 * (q_b, in σ), q_n Gauss–Legendre nodes each. */
FT_INLINE ft_f ft_spec_side(const ft_lobe *lb, const ft_dirs *d, float sign, ft_f u0, ft_f u1)
{
    ft_f total = 0.0f;
    ft_f lo = u0;
    const ft_args *a = lb->a;
    for (int k = 1; k <= a->q_nb; ++k) {
        ft_f hi = k < a->q_nb ? clamp(a->q_b[k] * lb->sigma, u0, u1) : u1;
        ft_f hl = 0.5f * (hi - lo); /* ≥ 0; an empty piece adds 0 */
        ft_f mid = 0.5f * (hi + lo);
        ft_f sum = 0.0f;
        for (int j = 0; j < a->q_n; ++j)
            sum += a->q_w[j] * ft_spec_integrand(lb, d, ft_fma(hl, a->q_x[j], mid), sign);
        total = ft_fma(hl, sum, total);
        lo = fmax(lo, hi);
    }
    return total;
}

/* ∫_a^b S(φ) cos(φ − φ_E) [ρ_L cos(φ − φ_L)] dφ (3.6), split at the peak. */
FT_INLINE ft_f ft_spec_integral(const ft_lobe *lb, const ft_dirs *d, ft_f a, ft_f b)
{
    a = fmax(a, lb->peak - lb->hsup);
    b = fmin(b, lb->peak + lb->hsup);
    /* each side of the peak as distances [u0, u1] from it; empty sides have u1 = u0 */
    ft_f r0 = fmax(a, lb->peak) - lb->peak;
    ft_f r1 = fmax(b - lb->peak, r0);
    ft_f l0 = lb->peak - fmin(b, lb->peak);
    ft_f l1 = fmax(lb->peak - a, l0);
    return ft_spec_side(lb, d, 1.0f, r0, r1) + ft_spec_side(lb, d, -1.0f, l0, l1);
}

/* Add one arc's diffuse J and specular integral over its visible-and-lit interval. */
FT_INLINE void ft_arc_terms(ft_f cx, ft_f cy, ft_f lo, ft_f hi, const ft_f *ox, const ft_f *oy,
                         int n_occ, const ft_dirs *d, const ft_lobe *lb, ft_f *J, ft_f *S)
{
    ft_f av, bv, al, bl;
    ft_visible_arc(cx, cy, lo, hi, ox, oy, n_occ, d->phi_e, &av, &bv);
    ft_visible_arc(cx, cy, lo, hi, ox, oy, n_occ, d->phi_l, &al, &bl);
    ft_f a = fmax(av, al), b = fmax(fmin(bv, bl), a); /* b = a: empty, adds 0 */
    *J += ft_F_diff(a, b, d);
    *S += ft_spec_integral(lb, d, a, b);
}

#endif /* FIBERTAB_H */
