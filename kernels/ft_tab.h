/* ft_tab.h: the tabulation kernels that compute each quantity once (the default engine).
 *
 * The direct kernel of ft_entry.h evaluates every table cell from scratch. Most of that work
 * depends on fewer axes than the cell has, so here it is split by what it depends on:
 *
 *   ft_setup_arcs     per (H, φ):          the visible arc of each fibre of the tile (§3.3)
 *   ft_setup_triples  per (H, φ_L, φ_E):   visible ∩ lit intervals, the closed-form diffuse
 *                                          (§3.4), the normalisation (3.2) and the specular
 *                                          quadrature nodes, which do not depend on θ
 *   ft_tabulate_fast  per (θ_L, θ_V) pair of a triple, FT_W pairs in the lanes of a work item:
 *                                          per node one FMA, a max and the power
 *
 * Phong lobe, (1.2): R(φ)·V = cos(θ_L + θ_V) − 2 ρ_L ρ_V sin²(φ − φ*), φ* = (φ_L + φ_E)/2.
 * The peak φ* depends on the triple alone, and θ enters only through top = cos(θ_L + θ_V) and
 * A2 = 2 ρ_L ρ_V. So the quadrature nodes φ_k of (3.6) can be fixed per triple: graded pieces
 * from φ* outwards (first width FT_Q_W0 ~ the narrowest lobe that matters, each FT_Q_G times the
 * last), FT_Q_M Gauss–Legendre nodes each, which resolve every lobe width from FT_Q_W0 up to the
 * whole arc. A node is stored as (sin²(φ_k − φ*), weight with cos(φ_k − φ_E) [cos(φ_k − φ_L)]
 * and 1/(P cos φ_E) folded in), and a cell's specular is Σ_k w_k (1 − x_k)^n with
 * x_k = x0 + A2 s_k, x0 = 2 sin²((θ_L + θ_V)/2) (the cancellation-free form of the direct kernel).
 *
 * Where the lobe's support edge (x = 1) can fall inside an arc with a kink or jump of low
 * order (Phong, n < FT_SHARED_MIN_N on the host side) and where the peak moves with θ (Blinn),
 * fixed nodes do not converge fast enough: FT_SHARED = 0 then integrates per cell, like the
 * direct kernel, over the triple's intervals (still without any visibility work per cell).
 *
 * The setup kernels are built with FT_W = 1 (one triple per work item); the main kernel with
 * the device's width. Build options besides those of fibertab.h:
 *   FT_N_ARCS, FT_N_FLOORS   the tile's arcs and floor segments (the model's .cl file)
 *   FT_SHARED                1: shared nodes (above); 0: per-cell quadrature
 *   FT_Q_M, FT_Q_X, FT_Q_WT  Gauss–Legendre rule of one piece of the shared nodes
 *   FT_Q_W0, FT_Q_G          the first piece's width and the growth factor
 *   FT_K_MAX                 node slots per triple
 *   FT_N_REAL, FT_N_INT, FT_LOG1P_*, FT_LOG2_*, FT_EXP2_*   the power (fibertab.h ft_powx)
 *   FT_OUT_HALF              1: store half floats (vstore_half, round to nearest even)
 */
#ifndef FT_TAB_H
#define FT_TAB_H
#ifdef FT_FAST /* only the fast builds (fibertab.tabulate.fast_kernel_defines) */

#ifndef FT_N_FLOORS
#define FT_N_FLOORS 0
#endif
#define FT_N_SEG (FT_N_ARCS + FT_N_FLOORS)
#ifndef FT_OUT_HALF
#define FT_OUT_HALF 0
#endif

/* a triple's header: floats at hdr[t·FT_HDR + i] */
#define FT_H_JN 0     /* J / (P cos φ_E): I_d = ρ_L · this */
#define FT_H_INV_CL 1 /* 1 / cos φ_L, for BRDF tables */
#define FT_H_PHI_L 2
#define FT_H_PHI_E 3
#define FT_H_INV_DEN 4 /* 1 / (P cos φ_E) */
#define FT_H_FLOOR 5   /* the lit-and-visible floor length, over P cos φ_E (per-cell mode) */
#define FT_H_SEG 6     /* then (a, b) of each arc's visible-and-lit interval */
#define FT_HDR (FT_H_SEG + 2 * FT_N_ARCS)

#if FT_W == 1
/* ---- setup passes: one (H, φ) or one triple per work item ------------------------------ */

/* The visible interval of each arc and floor segment of the tile at H, towards φ: seg[s] =
 * (a, b), b ≤ a empty; arcs in φ, floors in x. */
__kernel void ft_setup_arcs(__global const float *phis, const int n_phi,
                            __global const float *hs, const int n_h,
                            const float p0, const float p1, __global float2 *out)
{
    int i = get_global_id(0);
    if (i >= n_phi * n_h)
        return;
    int i_h = i / n_phi;
    float phi = phis[i % n_phi], H = hs[i_h];
    for (int j = 0; j < FT_N_ARCS; ++j) {
        float cx, cy, lo, hi, ox[FT_MAX_OCC], oy[FT_MAX_OCC], a, b;
        int n_occ = ft_tile_arc(j, H, p0, p1, &cx, &cy, &lo, &hi, ox, oy);
        ft_visible_arc(cx, cy, lo, hi, ox, oy, n_occ, phi, &a, &b);
        out[i * FT_N_SEG + j] = (float2)(a, b);
    }
#if FT_N_FLOORS
    for (int j = 0; j < FT_N_FLOORS; ++j) {
        float x0, x1, ox[FT_MAX_OCC], oy[FT_MAX_OCC], a, b;
        int n_occ = ft_tile_floor(j, H, p0, p1, &x0, &x1, ox, oy);
        ft_visible_floor(x0, x1, ox, oy, n_occ, phi, &a, &b);
        out[i * FT_N_SEG + FT_N_ARCS + j] = (float2)(a, b);
    }
#endif
}

#if FT_SHARED
__constant float ft_q_x[FT_Q_M] = FT_Q_X;
__constant float ft_q_w[FT_Q_M] = FT_Q_WT;

/* Append the nodes of one side of the peak, u ∈ [u0, u1] from it, in graded pieces. */
inline int ft_side_nodes(float u0, float u1, float sign, float ce_c, float ce_s, float cl_c,
                         float cl_s, float inv_den, int k, __global float2 *nodes)
{
    float lo = 0.0f, hi = FT_Q_W0;
    while (lo < u1 && k + FT_Q_M <= FT_K_MAX) {
        float a = clamp(lo, u0, u1), b = clamp(hi, u0, u1);
        if (b > a) {
            float hl = 0.5f * (b - a), mid = 0.5f * (b + a);
            for (int j = 0; j < FT_Q_M; ++j) {
                float cu, su = ft_sincos_small(ft_fma(hl, ft_q_x[j], mid), &cu);
                /* cos(φ − φ_E) at φ = φ* + sign·u, φ* − φ_E = δ_E */
                float w = hl * ft_q_w[j] * inv_den * (ce_c * cu - sign * ce_s * su);
#if FT_SPEC_COS
                w *= cl_c * cu - sign * cl_s * su;
#endif
                nodes[k++] = (float2)(su * su, w);
            }
        }
        lo = hi;
        hi *= FT_Q_G;
    }
    return k;
}
#endif

/* Per (H, φ_L, φ_E): the header of FT_HDR floats and, with FT_SHARED, the nodes. Triple t is
 * (i_h, i_pl, i_pe) = (tri_h[t], tri_pl[t], tri_pe[t]); the (H, φ) setup has φ_L at row i_pl
 * and φ_E at row n_pl + i_pe of each H. */
__kernel void ft_setup_triples(__global const int *tri_h, __global const int *tri_pl,
                               __global const int *tri_pe, const int t0, const int n_tri,
                               __global const float *ph_l, __global const float *ph_e,
                               __global const float *hs, const int n_pl, const int n_pe,
                               __global const float2 *seg, const float p0, const float p1,
                               __global float *hdr, __global float2 *nodes,
                               __global int *n_nodes)
{
    int t = get_global_id(0), tg = t0 + t; /* in this batch, in the whole table */
    if (t >= n_tri)
        return;
    int i_h = tri_h[tg], n_phi = n_pl + n_pe;
    float phi_l = ph_l[tri_pl[tg]], phi_e = ph_e[tri_pe[tg]], H = hs[i_h];
    __global const float2 *sl = seg + (i_h * n_phi + tri_pl[tg]) * FT_N_SEG;
    __global const float2 *se = seg + (i_h * n_phi + n_pl + tri_pe[tg]) * FT_N_SEG;
    __global float *h = hdr + (long)t * FT_HDR;
    float P = ft_tile_period(H, p0, p1);
    float cos_e = cos(phi_e), cos_l = cos(phi_l);
    float inv_den = 1.0f / (P * cos_e);
    /* cos(φ_L − φ_E), sin and cos of δ_E = φ* − φ_E and δ_L = φ* − φ_L = −δ_E */
    float delta = 0.5f * (phi_l - phi_e);
    float d_c, d_s = sincos(delta, &d_c);
    float c_le = ft_fma(d_c, d_c, -d_s * d_s);
    float peak = 0.5f * (phi_l + phi_e);
    float J = 0.0f;
    int k = 0;
    for (int j = 0; j < FT_N_ARCS; ++j) {
        float a = fmax(sl[j].x, se[j].x), b = fmax(fmin(sl[j].y, se[j].y), a);
        h[FT_H_SEG + 2 * j] = a;
        h[FT_H_SEG + 2 * j + 1] = b;
        /* (3.4) F(b) − F(a) = ½ w cos(φ_L − φ_E) + ½ sin w cos(a + b − φ_L − φ_E), w = b − a */
        float w = b - a;
        J += 0.5f * ft_fma(w, c_le, sin(w) * cos((a - phi_l) + (b - phi_e)));
#if FT_SHARED
        if (b > a) {
            /* right of the peak: u ∈ [max(a, φ*) − φ*, b − φ*]; left: [φ* − min(b, φ*), φ* − a] */
            float r0 = fmax(a, peak) - peak, r1 = fmax(b - peak, r0);
            float l0 = peak - fmin(b, peak), l1 = fmax(peak - a, l0);
            k = ft_side_nodes(r0, r1, 1.0f, d_c, d_s, d_c, -d_s, inv_den, k, nodes + (long)t * FT_K_MAX);
            k = ft_side_nodes(l0, l1, -1.0f, d_c, d_s, d_c, -d_s, inv_den, k, nodes + (long)t * FT_K_MAX);
        }
#endif
    }
    float floor_len = 0.0f;
#if FT_N_FLOORS
    for (int j = 0; j < FT_N_FLOORS; ++j) {
        float2 fl = sl[FT_N_ARCS + j], fe = se[FT_N_ARCS + j];
        floor_len += fmax(0.0f, fmin(fl.y, fe.y) - fmax(fl.x, fe.x));
    }
    /* the floor's normal is N (φ = 0): J gets cos φ_L cos φ_E per unit length */
    J += cos_l * cos_e * floor_len;
#if FT_SHARED
    if (floor_len > 0.0f && k < FT_K_MAX) {
        float sp = sin(peak);
        float w = floor_len * cos_e * inv_den;
#if FT_SPEC_COS
        w *= cos_l;
#endif
        nodes[(long)t * FT_K_MAX + k++] = (float2)(sp * sp, w);
    }
#endif
#endif
    h[FT_H_JN] = J * inv_den;
    h[FT_H_INV_CL] = 1.0f / cos_l;
    h[FT_H_PHI_L] = phi_l;
    h[FT_H_PHI_E] = phi_e;
    h[FT_H_INV_DEN] = inv_den;
    h[FT_H_FLOOR] = floor_len * inv_den;
    n_nodes[t] = k;
}
#endif /* FT_W == 1 */

/* ---- the main pass: FT_W (θ_L, θ_V) pairs of one triple per work item ------------------- */

#if FT_OUT_HALF
typedef half ft_out_t;
#define ft_put(v, i, p) vstore_half_rte((v), (i), (p))
#else
typedef float ft_out_t;
#define ft_put(v, i, p) ((p)[i] = (v))
#endif

/* Pair q (dimension 0, FT_W per work item, n_pair in all) of triple t0 + t (dimension 1:
 * t, whose setup is row t of hdr, nodes and n_nodes). Pair data per pair (host, float64 rounded to float): θ_L, θ_V, sin and cos of both,
 * x0 = 2 sin²((θ_L + θ_V)/2) = 1 − cos(θ_L + θ_V), A2 = 2 cos θ_L cos θ_V. A value goes to cell
 * tri_off[t] + pair_off[q] and, where the mirrors exist (offset ≥ 0), to tri_moff[t] (B → −B)
 * and pair_moff[q] (T → −T) combined with either. */
__kernel void ft_tabulate_fast(__global const float *pair_f, __global const long *pair_off,
                               __global const long *pair_moff, const int n_pair,
                               __global const long *tri_off, __global const long *tri_moff,
                               const int t0, __global const float *hdr,
                               __global const float2 *nodes, __global const int *n_nodes,
                               const float p0, const float p1,
                               __global ft_out_t *out_d, __global ft_out_t *out_s)
{
    int first = get_global_id(0) * FT_W;
    int t = get_global_id(1), tg = t0 + t; /* in this batch, in the whole table */
    if (first >= n_pair)
        return;
    float f[8][FT_W];
    for (int k = 0; k < FT_W; ++k) {
        int q = min(first + k, n_pair - 1);
        for (int c = 0; c < 8; ++c)
            f[c][k] = pair_f[q * 8 + c];
    }
    ft_f theta_l = ft_load(f[0]), theta_v = ft_load(f[1]);
    ft_f l_t = ft_load(f[2]), rho_l = ft_load(f[3]);
    ft_f v_t = ft_load(f[4]), rho_v = ft_load(f[5]);
    ft_f x0 = ft_load(f[6]), a2 = ft_load(f[7]);
    __global const float *h = hdr + (long)t * FT_HDR;
    int n_k = n_nodes[t];
    __global const float2 *nd = nodes + (long)t * FT_K_MAX;
    ft_f i_d, i_s = 0.0f;
#ifdef FT_BANKS
    /* (2.1), (2.2): the pair alone; the host stores ρ_L^p in the A2 slot */
    i_d = a2;
    i_s = select((ft_f)0.0f, ft_powx(x0), x0 < 1.0f);
#elif FT_SHARED
    i_d = rho_l * h[FT_H_JN];
    for (int k = 0; k < n_k; ++k) {
        float2 node = nd[k];
        i_s = ft_fma(ft_powx(ft_fma(a2, node.x, x0)), node.y, i_s);
    }
#if FT_SPEC_COS
    i_s *= rho_l;
#endif
#else
    i_d = rho_l * h[FT_H_JN];
    ft_dirs d;
    d.theta_l = theta_l;
    d.theta_v = theta_v;
    d.phi_l = (ft_f)h[FT_H_PHI_L];
    d.phi_e = (ft_f)h[FT_H_PHI_E];
    d.l_t = l_t;
    d.rho_l = rho_l;
    d.v_t = v_t;
    d.rho_v = rho_v;
    ft_lobe lb = ft_make_lobe(&d, FT_N_REAL);
    for (int j = 0; j < FT_N_ARCS; ++j)
        i_s += ft_spec_integral(&lb, &d, (ft_f)h[FT_H_SEG + 2 * j], (ft_f)h[FT_H_SEG + 2 * j + 1]);
    i_s *= h[FT_H_INV_DEN];
#if FT_N_FLOORS
    if (h[FT_H_FLOOR] > 0.0f) {
        ft_f s0 = ft_lobe_at(&lb, -lb.peak) * cos(d.phi_e) * h[FT_H_FLOOR];
#if FT_SPEC_COS
        s0 *= rho_l * cos(d.phi_l);
#endif
        i_s += s0;
    }
#endif
#endif
    /* the stored quantity (ft_entry.h's ft_quantity, with 1/cos φ_L from the triple) */
    i_d = clamp(i_d, 0.0f, 1.0f);
    i_s = clamp(i_s, 0.0f, 1.0f);
#if FT_BRDF
    ft_f inv = h[FT_H_INV_CL] / rho_l;
    i_d *= inv;
    i_s *= inv;
#endif
    float rd[FT_W], rs[FT_W];
    ft_store(i_d, rd);
    ft_store(i_s, rs);
    long to = tri_off[tg], tm = tri_moff[tg];
    for (int k = 0; k < FT_W && first + k < n_pair; ++k) {
        long po = pair_off[first + k], pm = pair_moff[first + k];
        ft_put(rd[k], to + po, out_d);
        ft_put(rs[k], to + po, out_s);
        if (tm >= 0) {
            ft_put(rd[k], tm + po, out_d);
            ft_put(rs[k], tm + po, out_s);
        }
        if (pm >= 0) {
            ft_put(rd[k], to + pm, out_d);
            ft_put(rs[k], to + pm, out_s);
            if (tm >= 0) {
                ft_put(rd[k], tm + pm, out_d);
                ft_put(rs[k], tm + pm, out_s);
            }
        }
    }
}

#endif /* FT_FAST */
#endif /* FT_TAB_H */
