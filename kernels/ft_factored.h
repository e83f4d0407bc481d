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
 * ft_factored_planes runs in the fast kernels' main program (FT_W lanes: consecutive φ_E of one
 * (H, φ_L) row, like ft_tabulate_fast, and the nodes' [node][φ_E] layout that ft_setup_triples
 * writes for it), built only when FT_FACTORED is defined, which the dense tabulation never
 * defines. Build options besides ft_tab.h's:
 *   FT_N_R     the r samples (private accumulators)
 * The power is ft_powx of fibertab.h, as in ft_tab.h.
 */
#ifndef FT_FACTORED_H
#define FT_FACTORED_H
#if defined(FT_FAST) && defined(FT_FACTORED)

/* FT_W consecutive φ_E (dimension 0: block of the row) of one (H, φ_L) row of triples
 * (dimension 1: row of this batch, triples t = row·n_pe + i_pe; the table's t0 + t at
 * (i_h, i_pl) = (tri_h, tri_pl)[t0 + t]): every plane into
 * out[((i_h n_pl + i_pl) (FT_N_R + 1) + plane) n_pe + i_pe] and, with mirror (B → −B: D and G are
 * even in (φ_L, φ_E) together), reversed into the row n_pl − 1 − i_pl at n_pe − 1 − i_pe.
 * rs: the r samples; r_scale: √(1 + κ r_j). */
__kernel void ft_factored_planes(__global const int *tri_h, __global const int *tri_pl,
                                 const int t0, __global const float *rs,
                                 __global const float *r_scale, const int n_pl, const int n_pe,
                                 const int mirror, __global const float *hdr,
                                 __global const float *node_s2, __global const float *node_w,
                                 __global const int *n_nodes, __global float *out)
{
    const int pe0 = get_global_id(0) * FT_W, row = get_global_id(1);
    if (pe0 >= n_pe)
        return;
    const int lanes = min(FT_W, n_pe - pe0);
    const int t_first = row * n_pe + pe0; /* this batch's triple of lane 0 */
    const int i_h = tri_h[t0 + t_first], i_pl = tri_pl[t0 + t_first];
    const long base = ((long)(i_h * n_pl + i_pl) * (FT_N_R + 1)) * n_pe + pe0;
    const long mbase = mirror ? ((long)(i_h * n_pl + (n_pl - 1 - i_pl)) * (FT_N_R + 1)) * n_pe
                                    + (n_pe - pe0 - lanes)
                              : -1;
    float jn[FT_W];
    int n_k = 0;
    for (int k = 0; k < FT_W; ++k) {
        const int t = t_first + min(k, lanes - 1);
        jn[k] = hdr[(long)t * FT_HDR + FT_H_JN];
        n_k = max(n_k, n_nodes[t]);
    }
    ft_f g[FT_N_R];
    for (int j = 0; j < FT_N_R; ++j)
        g[j] = (ft_f)0.0f;
#if FT_SHARED
    /* node by node (sorted by s), each r while r s < 1 in some lane: r grows with j, so the
     * support shrinks; a lane past its own support adds (1 − x)^n = 0 for x ≥ 1 */
    __global const float *s2 = node_s2 + ((long)row * FT_K_MAX) * n_pe + pe0;
    __global const float *wt = node_w + ((long)row * FT_K_MAX) * n_pe + pe0;
    for (int k = 0; k < n_k; ++k) {
        float s_min = s2[k * n_pe];
        for (int l = 1; l < lanes; ++l)
            s_min = fmin(s_min, s2[k * n_pe + l]);
        const ft_f s = ft_loadg(s2 + k * n_pe), w = ft_loadg(wt + k * n_pe);
        for (int j = 0; j < FT_N_R; ++j) {
            const float r = rs[j];
            if (r * s_min >= 1.0f)
                break;
            g[j] = ft_fma(w, ft_powx(r * s), g[j]);
        }
    }
#else
    /* per r sample, the direct quadrature of (3.6) with the lobe (1 − r sin²u)^n: x0 = 0, 2A = r */
    float phe[FT_W], inv_den[FT_W], fl[FT_W], seg[2 * FT_N_ARCS + 1][FT_W];
    for (int k = 0; k < FT_W; ++k) {
        __global const float *h = hdr + (long)(t_first + min(k, lanes - 1)) * FT_HDR;
        phe[k] = h[FT_H_PHI_E];
        inv_den[k] = h[FT_H_INV_DEN];
        fl[k] = h[FT_H_FLOOR];
        for (int a = 0; a < 2 * FT_N_ARCS; ++a)
            seg[a][k] = h[FT_H_SEG + a];
    }
    ft_dirs d;
    d.phi_l = hdr[(long)t_first * FT_HDR + FT_H_PHI_L];
    d.phi_e = ft_load(phe);
    d.theta_l = d.theta_v = 0.0f;
    d.rho_l = d.rho_v = 1.0f; /* spec_cos' cos θ_L is the analytic factor */
    d.l_t = d.v_t = 0.0f;
    for (int j = 0; j < FT_N_R; ++j) {
        const float r = rs[j];
        ft_lobe lb;
        lb.n = FT_N_REAL;
        lb.amp = 0.5f * r;
        lb.x0 = 0.0f;
        lb.peak = 0.5f * (d.phi_l + d.phi_e);
        lb.hsup = r > 1.0f ? asin(sqrt(1.0f / r)) : FT_HALF_PI;
        const float nr = FT_N_REAL * r; /* the lobe's Gaussian width 1/√(2 n r); none for n r = 0 */
        lb.sigma = nr > 0.0f ? sqrt(0.5f / nr) : FT_WIDE;
        lb.ce_s = sincos(lb.peak - d.phi_e, &lb.ce_c);
        lb.cl_s = sincos(lb.peak - d.phi_l, &lb.cl_c);
        ft_f S = 0.0f;
        for (int a = 0; a < FT_N_ARCS; ++a)
            S += ft_spec_integral(&lb, &d, ft_load(seg[2 * a]), ft_load(seg[2 * a + 1]));
        S *= ft_load(inv_den);
#if FT_N_FLOORS
        /* the floor's normal N: φ = 0, u = −φ*; its length over P cos φ_E is FT_H_FLOOR */
        ft_f s0 = ft_lobe_at(&lb, -lb.peak) * cos(d.phi_e) * ft_load(fl);
#if FT_SPEC_COS
        s0 *= cos(d.phi_l);
#endif
        S += s0;
#endif
        g[j] = S;
    }
#endif
    ft_put_row(ft_vmax(ft_load(jn), 0.0f), lanes, base, mbase, out);
    for (int j = 0; j < FT_N_R; ++j)
        ft_put_row(ft_vmax(g[j], 0.0f) * r_scale[j], lanes, base + (long)(j + 1) * n_pe,
                   mirror ? mbase + (long)(j + 1) * n_pe : -1, out);
}

#endif
#endif /* FT_FACTORED_H */
