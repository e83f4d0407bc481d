/* ft_factored.h: the factors of a factored table (docs/FORMAT.md §13, docs/MODEL.md §3.5).
 *
 * Per (H, φ_L, φ_E) triple, after ft_tab.h's setup passes (ft_setup_arcs, ft_setup_triples: the
 * visible ∩ lit intervals, J and the shared specular nodes), one work item writes
 *
 *   plane 0:      D = J / (P cos φ_E)                          (the triple header's FT_H_JN)
 *   plane 1 + j:  Ĝ(r_j) = √(1 + κ r_j) · Σ_k w_k (1 − r_j s_k)^n
 *
 * With the Phong lobe, R(φ)·V = c − A2 sin²(φ − φ*) = c (1 − r sin²(φ − φ*)), r = A2 / c, so the
 * specular of every (θ_L, θ_V) with c > 0 is c^n G(r): the fast kernel's nodes (s_k = sin²(φ_k − φ*),
 * w_k with cos(φ_k − φ_E) [cos(φ_k − φ_L)] and 1/(P cos φ_E) folded in, sorted by s) are those of
 * G at every r, and a node stops counting at r s_k ≥ 1 (the lobe's support). Where ft_tab.h
 * integrates per cell (FT_SHARED = 0: exponents below SharedNodes.MIN_EXPONENT), G(r_j) is the
 * per-cell quadrature of fibertab.h over the triple's intervals, with the lobe x = r sin²u.
 *
 * The entries ft_factored_planes_{int,real,big} (shared nodes, the power's way a constant, as
 * ft_tabulate_fast_*) and ft_factored_planes_cells (per-cell quadrature) are kernels of the fast
 * kernels' main program: FT_W lanes are consecutive φ_E of one (H, φ_L) row, like ft_tab.h's main
 * pass, over the nodes' [node][φ_E] layout that ft_setup_triples writes for it. They take the
 * same argument block (fibertab.h ft_args: the exponent, n·L, the power, the quadrature rule),
 * so a factored table builds no program of its own (PoCL compiles a kernel at its first launch:
 * a dense table never compiles these). The r samples go FT_R_BLOCK at a time through private
 * accumulators. The power is ft_powx of fibertab.h, as in ft_tab.h.
 */
#ifndef FT_FACTORED_H
#define FT_FACTORED_H
#if defined(FT_FAST) && !defined(FT_SETUP_ONLY) && FT_N_ARCS

/* FT_R_BLOCK (fibertab/tabulate/layout.py R_BLOCK): r samples per pass over a triple's nodes
 * (private accumulators). The host pads rs with FT_R_BLOCK samples of 1e30 past the last, so
 * that the shared-node loop over a block has that constant length (10 % faster than stopping
 * at the block's own count): a padded r is past every support but where s_min = 0, and a
 * padded term is never stored. */

/* One node's terms w (1 − r_j s)^n into g[j] for nj samples rj, up to the first
 * past every lane's support (r s_min ≥ 1), the power's way `mode` a constant (ft_powx of
 * fibertab.h, with the same values): the run-time switches of ft_pow_int (on n) and ft_pow_big
 * (on its fit's terms) are taken once per node, outside the loop over r. Taken once per term,
 * as ft_powx does, they made this kernel 1.6× slower (its loop body is one FMA and a few
 * multiplies); unrolled per case, its first compile (once per device: PoCL caches it) takes
 * 0.5 to 1.3 s longer on 2 shared cores. */
#define FT_FAC_TERMS(pw)                                                                         \
    for (int j = 0; j < nj; ++j) {                                                              \
        const float r = rj[j];                                                                  \
        if (r * s_min >= 1.0f)                                                                  \
            break;                                                                              \
        const ft_f x = r * s;                                                                   \
        g[j] = ft_fma(w, (pw), g[j]);                                                           \
    }
#define FT_FAC_INT(k)                                                                            \
    case k:                                                                                     \
        FT_FAC_TERMS(ft_pow_k(ft_fac_base(a, x), k))                                            \
        return;
#define FT_FAC_INT8(k) FT_FAC_INT(k) FT_FAC_INT(k + 1) FT_FAC_INT(k + 2) FT_FAC_INT(k + 3) \
    FT_FAC_INT(k + 4) FT_FAC_INT(k + 5) FT_FAC_INT(k + 6) FT_FAC_INT(k + 7)
#define FT_FAC_INT64(k) FT_FAC_INT8(k) FT_FAC_INT8(k + 8) FT_FAC_INT8(k + 16) FT_FAC_INT8(k + 24) \
    FT_FAC_INT8(k + 32) FT_FAC_INT8(k + 40) FT_FAC_INT8(k + 48) FT_FAC_INT8(k + 56)
#define FT_FAC_BIG(k)                                                                            \
    case k:                                                                                     \
        FT_FAC_TERMS(x >= a->x_cut ? (ft_f)0.0f : ft_exp2_neg(a->n * x * ft_log1p_q(a, x, k)))  \
        return;

/* ft_pow_int's base: 1 − x, 0 below b_min */
FT_INLINE ft_f ft_fac_base(const ft_args *a, ft_f x)
{
    ft_f q = 1.0f - x;
    return q > a->b_min ? q : (ft_f)0.0f;
}

FT_INLINE void ft_fac_node(const ft_args *a, __global const float *rj, const ft_f s, const ft_f w,
                           const float s_min, const int nj, ft_f *g, const int mode)
{
    if (mode == 0) {
        switch (a->n_int) {
            FT_FAC_INT64(0)
            FT_FAC_INT64(64)
            FT_FAC_INT(128)
        }
        return; /* ft_pow_int: 0 */
    }
    if (mode == 2) {
        switch (a->log1p_n) {
            FT_FAC_BIG(1) FT_FAC_BIG(2) FT_FAC_BIG(3) FT_FAC_BIG(4)
            FT_FAC_BIG(5) FT_FAC_BIG(6) FT_FAC_BIG(7)
        default:
            FT_FAC_TERMS(x >= a->x_cut ? (ft_f)0.0f : ft_exp2_neg(a->n * x * ft_log1p_q(a, x, FT_LOG1P_N)))
            return;
        }
    }
    FT_FAC_TERMS(ft_powx(a, x)) /* the real way (no switch), or the block's */
}

/* FT_W consecutive φ_E (dimension 0: block of the row) of one (H, φ_L) row of triples
 * (dimension 1: row of this batch, triples t = row·n_pe + i_pe; the table's t0 + t at
 * (i_h, i_pl) = (tri_h, tri_pl)[t0 + t]): every plane into
 * out[((i_h n_pl + i_pl) (n_r + 1) + plane) n_pe + i_pe] and, with mirror (B → −B: D and G are
 * even in (φ_L, φ_E) together), reversed into the row n_pl − 1 − i_pl at n_pe − 1 − i_pe.
 * rs: the n_r samples of r; r_scale: √(1 + κ r_j). `shared` and the power's `mode` (−1: the
 * block's) are constants of each entry point below. */
FT_INLINE void ft_factored_main(__global const int *tri_h, __global const int *tri_pl,
                                const int t0, __global const float *rs,
                                __global const float *r_scale, const int n_r, const int n_pl,
                                const int n_pe, const int mirror, __global const float *hdr,
                                __global const float *node_s2, __global const float *node_w,
                                __global const int *n_nodes, __constant const float *args,
                                __global ft_out_t *out, const int shared, const int mode)
{
    const int pe0 = get_global_id(0) * FT_W, row = get_global_id(1);
    if (pe0 >= n_pe)
        return;
    ft_args a = ft_unpack(args);
    if (mode >= 0)
        a.mode = mode;
    const int k_max = a.k_max;
    const int lanes = min(FT_W, n_pe - pe0);
    const int t_first = row * n_pe + pe0; /* this batch's triple of lane 0 */
    const int i_h = tri_h[t0 + t_first], i_pl = tri_pl[t0 + t_first];
    const long base = ((long)(i_h * n_pl + i_pl) * (n_r + 1)) * n_pe + pe0;
    const long mbase = mirror ? ((long)(i_h * n_pl + (n_pl - 1 - i_pl)) * (n_r + 1)) * n_pe
                                    + (n_pe - pe0 - lanes)
                              : -1;
    float jn[FT_W], phe[FT_W], inv_den[FT_W], fl[FT_W], seg[2 * FT_N_ARCS + 1][FT_W];
    int n_k = 0;
    for (int k = 0; k < FT_W; ++k) {
        const int t = t_first + min(k, lanes - 1);
        __global const float *h = hdr + (long)t * FT_HDR;
        jn[k] = h[FT_H_JN];
        phe[k] = h[FT_H_PHI_E];
        inv_den[k] = h[FT_H_INV_DEN];
        fl[k] = h[FT_H_FLOOR];
        for (int j = 0; j < 2 * FT_N_ARCS; ++j)
            seg[j][k] = h[FT_H_SEG + j];
        n_k = max(n_k, n_nodes[t]);
    }
    ft_put_row(ft_vmax(ft_load(jn), 0.0f), lanes, base, mbase, out);
    __global const float *s2 = node_s2 + ((long)row * k_max) * n_pe + pe0;
    __global const float *wt = node_w + ((long)row * k_max) * n_pe + pe0;
    ft_dirs d; /* per-cell quadrature: θ = 0, so ρ_L = 1 (spec_cos' cos θ_L is the analytic factor) */
    d.phi_l = hdr[(long)t_first * FT_HDR + FT_H_PHI_L];
    d.phi_e = ft_load(phe);
    d.theta_l = d.theta_v = 0.0f;
    d.rho_l = d.rho_v = 1.0f;
    d.l_t = d.v_t = 0.0f;
    for (int j0 = 0; j0 < n_r; j0 += FT_R_BLOCK) {
        const int nj = min(FT_R_BLOCK, n_r - j0);
        ft_f g[FT_R_BLOCK];
        for (int j = 0; j < FT_R_BLOCK; ++j)
            g[j] = (ft_f)0.0f;
        if (shared) {
            /* node by node (sorted by s), each r while r s < 1 in some lane: r grows with j, so
             * the support shrinks; a lane past its own support adds (1 − x)^n = 0 for x ≥ 1 */
            for (int k = 0; k < n_k; ++k) {
                float s_min = s2[k * n_pe];
                for (int l = 1; l < lanes; ++l)
                    s_min = fmin(s_min, s2[k * n_pe + l]);
                if (rs[j0] * s_min >= 1.0f)
                    break;
                const ft_f s = ft_loadg(s2 + k * n_pe), w = ft_loadg(wt + k * n_pe);
                ft_fac_node(&a, rs + j0, s, w, s_min, FT_R_BLOCK, g, mode >= 0 ? mode : a.mode);
            }
        } else {
            /* the direct quadrature of (3.6) with the lobe (1 − r sin²u)^n: x0 = 0, 2A = r */
            for (int j = 0; j < nj; ++j) {
                const float r = rs[j0 + j];
                ft_lobe lb;
                lb.a = &a;
                lb.amp = 0.5f * r;
                lb.x0 = 0.0f;
                lb.peak = 0.5f * (d.phi_l + d.phi_e);
                lb.hsup = r > 1.0f ? asin(sqrt(1.0f / r)) : FT_HALF_PI;
                const float nr = a.n * r; /* the lobe's Gaussian width 1/√(2 n r); none for n r = 0 */
                lb.sigma = nr > 0.0f ? sqrt(0.5f / nr) : FT_WIDE;
                lb.ce_s = sincos(lb.peak - d.phi_e, &lb.ce_c);
                lb.cl_s = sincos(lb.peak - d.phi_l, &lb.cl_c);
                ft_f S = 0.0f;
                for (int arc = 0; arc < FT_N_ARCS; ++arc)
                    S += ft_spec_integral(&lb, &d, ft_load(seg[2 * arc]), ft_load(seg[2 * arc + 1]));
                S *= ft_load(inv_den);
#if FT_N_FLOORS
                /* the floor's normal N: φ = 0, u = −φ*; its length over P cos φ_E is FT_H_FLOOR */
                ft_f s0 = ft_lobe_at(&lb, -lb.peak) * cos(d.phi_e) * ft_load(fl);
                if (a.spec_cos)
                    s0 *= cos(d.phi_l);
                S += s0;
#endif
                g[j] = S;
            }
        }
        for (int j = 0; j < nj; ++j)
            ft_put_row(ft_vmax(g[j], 0.0f) * r_scale[j0 + j], lanes, base + (long)(j0 + j + 1) * n_pe,
                       mirror ? mbase + (long)(j0 + j + 1) * n_pe : -1, out);
    }
}

#define FT_FACTORED_ENTRY(name, shared, mode)                                                    \
    __kernel void name(__global const int *tri_h, __global const int *tri_pl, const int t0,     \
                       __global const float *rs, __global const float *r_scale, const int n_r,  \
                       const int n_pl, const int n_pe, const int mirror,                        \
                       __global const float *hdr, __global const float *node_s2,                \
                       __global const float *node_w, __global const int *n_nodes,               \
                       __constant const float *args, __global ft_out_t *out)                    \
    {                                                                                           \
        ft_factored_main(tri_h, tri_pl, t0, rs, r_scale, n_r, n_pl, n_pe, mirror, hdr, node_s2, \
                         node_w, n_nodes, args, out, shared, mode);                             \
    }
FT_FACTORED_ENTRY(ft_factored_planes_int, 1, 0)
FT_FACTORED_ENTRY(ft_factored_planes_real, 1, 1)
FT_FACTORED_ENTRY(ft_factored_planes_big, 1, 2)
FT_FACTORED_ENTRY(ft_factored_planes_cells, 0, -1)

#endif
#endif /* FT_FACTORED_H */
