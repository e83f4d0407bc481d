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
 * Built into the setup program (FT_W = 1) of the fast kernels when FT_FACTORED is defined, which
 * the dense tabulation never defines. Build options besides ft_tab.h's:
 *   FT_N_R     the r samples (private accumulators)
 * The power is ft_powx of fibertab.h, as in ft_tab.h.
 */
#ifndef FT_FACTORED_H
#define FT_FACTORED_H
#if defined(FT_FAST) && defined(FT_FACTORED) && FT_W == 1

/* The planes of triple t of this batch, the table's triple tg = t0 + t at
 * (i_h, i_pl, i_pe) = (tri_h, tri_pl, tri_pe)[tg], into out[((i_h n_pl + i_pl) n_planes + plane) n_pe + i_pe],
 * and, with mirror (B → −B: D and G are even in (φ_L, φ_E) together), at (n_pl − 1 − i_pl, n_pe − 1 − i_pe).
 * rs: the r samples; r_scale: √(1 + κ r_j). */
__kernel void ft_factored_planes(__global const int *tri_h, __global const int *tri_pl,
                                 __global const int *tri_pe, const int t0, const int count,
                                 __global const float *rs, __global const float *r_scale,
                                 const int n_pl, const int n_pe, const int mirror,
                                 __global const float *hdr, __global const float *node_s2,
                                 __global const float *node_w, __global const int *n_nodes,
                                 __global float *out)
{
    const int t = get_global_id(0);
    if (t >= count)
        return;
    const int tg = t0 + t;
    const int i_h = tri_h[tg], i_pl = tri_pl[tg], i_pe = tri_pe[tg];
    const long stride = n_pe; /* between planes */
    const long base = ((long)(i_h * n_pl + i_pl) * (FT_N_R + 1)) * n_pe + i_pe;
    const long mbase = ((long)(i_h * n_pl + (n_pl - 1 - i_pl)) * (FT_N_R + 1)) * n_pe + (n_pe - 1 - i_pe);
    __global const float *h = hdr + (long)t * FT_HDR;
    float g[FT_N_R];
    for (int j = 0; j < FT_N_R; ++j)
        g[j] = 0.0f;
#if FT_SHARED
    /* node by node (sorted by s), each r while r s < 1: r grows with j, so the support shrinks */
    const long node0 = ((long)(t / n_pe) * FT_K_MAX) * n_pe + t % n_pe;
    const int n_k = n_nodes[t];
    for (int k = 0; k < n_k; ++k) {
        const float s = node_s2[node0 + (long)k * n_pe], w = node_w[node0 + (long)k * n_pe];
        for (int j = 0; j < FT_N_R; ++j) {
            const float x = rs[j] * s;
            if (x >= 1.0f)
                break;
            g[j] = ft_fma(w, ft_powx(x), g[j]);
        }
    }
#else
    /* per r sample, the direct quadrature of (3.6) with the lobe (1 − r sin²u)^n: x0 = 0, 2A = r */
    ft_dirs d;
    d.phi_l = h[FT_H_PHI_L];
    d.phi_e = h[FT_H_PHI_E];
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
        lb.sigma = (r > 0.0f && FT_N_REAL > 0.0f) ? sqrt(1.0f / (2.0f * FT_N_REAL * r)) : FT_WIDE;
        lb.ce_s = sincos(lb.peak - d.phi_e, &lb.ce_c);
        lb.cl_s = sincos(lb.peak - d.phi_l, &lb.cl_c);
        float S = 0.0f;
        for (int a = 0; a < FT_N_ARCS; ++a)
            S += ft_spec_integral(&lb, &d, h[FT_H_SEG + 2 * a], h[FT_H_SEG + 2 * a + 1]);
        S *= h[FT_H_INV_DEN];
#if FT_N_FLOORS
        /* the floor's normal N: φ = 0, u = −φ*; its length over P cos φ_E is FT_H_FLOOR */
        float s0 = ft_lobe_at(&lb, -lb.peak) * cos(d.phi_e) * h[FT_H_FLOOR];
#if FT_SPEC_COS
        s0 *= cos(d.phi_l);
#endif
        S += s0;
#endif
        g[j] = S;
    }
#endif
    const float D = fmax(h[FT_H_JN], 0.0f);
    out[base] = D;
    if (mirror)
        out[mbase] = D;
    for (int j = 0; j < FT_N_R; ++j) {
        const float v = fmax(g[j], 0.0f) * r_scale[j];
        out[base + (j + 1) * stride] = v;
        if (mirror)
            out[mbase + (j + 1) * stride] = v;
    }
}

#endif
#endif /* FT_FACTORED_H */
