/* ft_tab.h: the tabulation kernels that compute each quantity once (the default engine).
 *
 * The direct kernel of ft_entry.h evaluates every table cell from scratch. Most of that work
 * depends on fewer axes than the cell has, so here it is split by what it depends on:
 *
 *   ft_setup_arcs     per (H, φ):          the visible arc of each fibre of the tile (§3.3)
 *   ft_setup_triples  per (H, φ_L, φ_E):   visible ∩ lit intervals, the closed-form diffuse
 *                                          (§3.4), the normalisation (3.2) and the specular
 *                                          quadrature nodes, which do not depend on θ
 *   ft_tabulate_fast_* / ft_tabulate_cells   the main pass (below), per (θ_L, θ_V) pair:
 *                     per node one FMA, a max and the power, and whole-vector stores of each
 *                     value and its mirror images
 *
 * Work items: ft_setup_arcs takes one (H, φ); ft_setup_triples one (H, φ_L) row of triples,
 * its φ_E one after another; the main pass FT_W consecutive φ_E of one (H, φ_L) row (the
 * lanes of its vectors; dimension 0 the block of the row, dimension 1 the row) over all the
 * (θ_L, θ_V) pairs, one after another.
 *
 * Phong lobe, (1.2): R(φ)·V = cos(θ_L + θ_V) − 2 ρ_L ρ_V sin²(φ − φ*), φ* = (φ_L + φ_E)/2.
 * The peak φ* depends on the triple alone, and θ enters only through cos(θ_L + θ_V) and
 * A2 = 2 ρ_L ρ_V. So the quadrature nodes φ_k of (3.6) can be fixed per triple: graded pieces
 * from φ* outwards (first width w0 ~ the narrowest lobe that matters, each FT_Q_G times the
 * last), FT_Q_M Gauss–Legendre nodes each, which resolve every lobe width from w0 up to the
 * whole arc. A node is stored as (sin²(φ_k − φ*), weight with cos(φ_k − φ_E) [cos(φ_k − φ_L)]
 * and 1/(P cos φ_E) folded in), and a cell's specular is Σ_k w_k (1 − x_k)^n with
 * x_k = x0 + A2 s_k, x0 = 2 sin²((θ_L + θ_V)/2) (the cancellation-free form of the direct kernel).
 *
 * Where the lobe's support edge (x = 1) can fall inside an arc with a kink or jump of low
 * order (Phong, n < SharedNodes.MIN_EXPONENT on the host side) and where the peak moves with
 * θ (Blinn), fixed nodes do not converge fast enough: the ft_tabulate_cells kernel then
 * integrate per cell, like the direct kernel, over the triple's intervals (still without any
 * visibility work per cell).
 *
 * One build serves every parameter value (docs/MODEL.md §3.5 has the maths): the exponent,
 * the shared nodes' first width w0 and slots k_max, n·L and the quantity come in the argument
 * block (fibertab.h ft_args); the main pass has an entry point per way of the power. Build
 * options besides those of fibertab.h (fibertab/tabulate/fast.py fast_program_defines):
 *   FT_N_ARCS, FT_N_FLOORS, FT_MAX_OCC   the tile's arcs, floor segments and occluders
 *                                        (Model.tile_segments, Model.tile_occluders)
 *   FT_P_*, FT_PAIR          slots of a (θ_L, θ_V) pair's data (fibertab/tabulate/layout.py PAIR)
 *   FT_H_*, FT_HDR           slots of a triple's header (layout.py header)
 *   FT_Q_M, FT_Q_X, FT_Q_WT  Gauss–Legendre rule of one piece of the shared nodes
 *   FT_Q_G                   the pieces' growth factor
 *   FT_K_CAP                 node slots per triple that any exponent up to 1e5 can need
 *   FT_SETUP_ONLY            the setup program: the setup kernels alone
 *   FT_OUT_HALF              1: store half floats (vstore_half, round to nearest even)
 */
#ifndef FT_TAB_H
#define FT_TAB_H
#ifdef FT_FAST /* only the fast builds (fibertab/tabulate/fast.py fast_program_defines) */

#define FT_N_SEG (FT_N_ARCS + FT_N_FLOORS)
#ifndef FT_OUT_HALF
#define FT_OUT_HALF 0
#endif

/* a triple's header: floats at hdr[t·FT_HDR + FT_H_*] (fibertab/tabulate/layout.py header) */

#if FT_W == 1
/* ---- setup passes: one (H, φ), or one (H, φ_L) row of triples, per work item ----------- */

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

__constant float ft_q_x[FT_Q_M] = FT_Q_X;
__constant float ft_q_w[FT_Q_M] = FT_Q_WT;

/* Append the nodes of one side of the peak, u ∈ [u0, u1] from it, in graded pieces (the first
 * w0 wide), to the private lists s2, wt (k of them so far, at most k_max). */
FT_INLINE int ft_side_nodes(float u0, float u1, float sign, float ce_c, float ce_s, float cl_c,
                         float cl_s, float inv_den, float w0, int k_max, int spec_cos, int k,
                         float *s2, float *wt)
{
    float lo = 0.0f, hi = w0;
    while (lo < u1 && k + FT_Q_M <= k_max) {
        float a = clamp(lo, u0, u1), b = clamp(hi, u0, u1);
        if (b > a) {
            float hl = 0.5f * (b - a), mid = 0.5f * (b + a);
            for (int j = 0; j < FT_Q_M; ++j) {
                float cu, su = ft_sincos_small(ft_fma(hl, ft_q_x[j], mid), &cu);
                /* cos(φ − φ_E) at φ = φ* + sign·u, φ* − φ_E = δ_E */
                float w = hl * ft_q_w[j] * inv_den * (ce_c * cu - sign * ce_s * su);
                if (spec_cos)
                    w *= cl_c * cu - sign * cl_s * su;
                s2[k] = su * su;
                wt[k] = w;
                ++k;
            }
        }
        lo = hi;
        hi *= FT_Q_G;
    }
    return k;
}

/* Per (H, φ_L, φ_E): the header of FT_HDR floats and, with shared nodes, the nodes, of the
 * batch's triple t, the table's tg: (i_h, i_pl, i_pe) = (tri_h, tri_pl, tri_pe)[tg]; the (H, φ)
 * setup has φ_L at row i_pl and φ_E at row n_pl + i_pe of each H. */
FT_INLINE void ft_setup_triple(int t, int tg, __global const int *tri_h,
                                __global const int *tri_pl, __global const int *tri_pe,
                                __global const float *ph_l, __global const float *ph_e,
                                __global const float *hs, const int n_pl, const int n_pe,
                                __global const float2 *seg, const float p0, const float p1,
                                const ft_args *arg, __global float *hdr, __global float *node_s2,
                                __global float *node_w, __global int *n_nodes)
{
    const int shared = arg->shared, k_max = arg->k_max, spec_cos = arg->spec_cos;
    const float w0 = arg->w0;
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
    /* the nodes of a (H, φ_L) row lie as [node][φ_E], so that lanes over φ_E load vectors */
    long node0 = ((long)(t / n_pe) * k_max) * n_pe + t % n_pe;
    float s2[FT_K_CAP], wt[FT_K_CAP]; /* built and sorted here, then written once */
    const int old_k = n_nodes[t];     /* the nodes the slot's previous triple wrote */
    for (int j = 0; j < FT_N_ARCS; ++j) {
        float a = fmax(sl[j].x, se[j].x), b = fmax(fmin(sl[j].y, se[j].y), a);
        h[FT_H_SEG + 2 * j] = a;
        h[FT_H_SEG + 2 * j + 1] = b;
        /* (3.4) F(b) − F(a) = ½ w cos(φ_L − φ_E) + ½ sin w cos(a + b − φ_L − φ_E), w = b − a */
        float w = b - a;
        J += 0.5f * ft_fma(w, c_le, sin(w) * cos((a - phi_l) + (b - phi_e)));
        if (shared && b > a) {
            /* right of the peak: u ∈ [max(a, φ*) − φ*, b − φ*]; left: [φ* − min(b, φ*), φ* − a] */
            float r0 = fmax(a, peak) - peak, r1 = fmax(b - peak, r0);
            float l0 = peak - fmin(b, peak), l1 = fmax(peak - a, l0);
            k = ft_side_nodes(r0, r1, 1.0f, d_c, d_s, d_c, -d_s, inv_den, w0, k_max, spec_cos, k, s2, wt);
            k = ft_side_nodes(l0, l1, -1.0f, d_c, d_s, d_c, -d_s, inv_den, w0, k_max, spec_cos, k, s2, wt);
        }
    }
    float floor_len = 0.0f;
#if FT_N_FLOORS
    for (int j = 0; j < FT_N_FLOORS; ++j) {
        float2 fl = sl[FT_N_ARCS + j], fe = se[FT_N_ARCS + j];
        floor_len += fmax(0.0f, fmin(fl.y, fe.y) - fmax(fl.x, fe.x));
    }
    /* the floor's normal is N (φ = 0): J gets cos φ_L cos φ_E per unit length */
    J += cos_l * cos_e * floor_len;
    if (shared && floor_len > 0.0f && k < k_max) {
        float sp = sin(peak);
        float w = floor_len * cos_e * inv_den;
        if (spec_cos)
            w *= cos_l;
        s2[k] = sp * sp;
        wt[k] = w;
        ++k;
    }
#endif
    h[FT_H_JN] = J * inv_den;
    h[FT_H_INV_CL] = 1.0f / cos_l;
    h[FT_H_PHI_L] = phi_l;
    h[FT_H_PHI_E] = phi_e;
    h[FT_H_INV_DEN] = inv_den;
    h[FT_H_FLOOR] = floor_len * inv_den;
    n_nodes[t] = k;
    if (!shared)
        return;
    /* Sort the nodes by sin²(φ − φ*): the lobe's support is sin² < (1 − x0)/A2, so a cell's
     * sum can stop at the first node past it (insertion sort: the list is ≤ 5 sorted runs).
     * Slots past the list hold s = 2 (past every support, sin² ≤ 1) and w = 0, for the lanes
     * of a vector that run past this triple's nodes: the host fills them once, and each triple
     * clears what the previous one in its slot wrote beyond its own list. */
    for (int i = 1; i < k; ++i) {
        float si = s2[i], wi = wt[i];
        int j = i - 1;
        for (; j >= 0 && s2[j] > si; --j) {
            s2[j + 1] = s2[j];
            wt[j + 1] = wt[j];
        }
        s2[j + 1] = si;
        wt[j + 1] = wi;
    }
    for (int i = 0; i < k; ++i) {
        node_s2[node0 + (long)i * n_pe] = s2[i];
        node_w[node0 + (long)i * n_pe] = wt[i];
    }
    /* what the row's previous triple in this slot left past k (the slots start filled) */
    for (int i = k; i < old_k; ++i) {
        node_s2[node0 + (long)i * n_pe] = 2.0f;
        node_w[node0 + (long)i * n_pe] = 0.0f;
    }
}
/* One (H, φ_L) row of this batch per work item (row r: triples r·n_pe + i, i < n_pe, of the
 * batch, t0 + r·n_pe + i of the table), its φ_E one after another: the row's node slots,
 * [node][φ_E], then fill line by line. */
__kernel void ft_setup_triples(__global const int *tri_h, __global const int *tri_pl,
                               __global const int *tri_pe, const int t0, const int n_rows,
                               __global const float *ph_l, __global const float *ph_e,
                               __global const float *hs, const int n_pl, const int n_pe,
                               __global const float2 *seg, const float p0, const float p1,
                               __constant const float *args, __global float *hdr,
                               __global float *node_s2, __global float *node_w,
                               __global int *n_nodes)
{
    const int r = get_global_id(0);
    if (r >= n_rows)
        return;
    const ft_args a = ft_unpack(args);
    for (int i = 0; i < n_pe; ++i) {
        const int t = r * n_pe + i;
        ft_setup_triple(t, t0 + t, tri_h, tri_pl, tri_pe, ph_l, ph_e, hs, n_pl, n_pe, seg, p0, p1,
                        &a, hdr, node_s2, node_w, n_nodes);
    }
}
/* The tile as the kernels see it (tests/test_kernel_layout.py holds it to the model's Python
 * profile): per H, the period, then per arc (cx, cy, lo, hi, n_occ, ox[FT_MAX_OCC],
 * oy[FT_MAX_OCC]) and per floor (x0, x1, n_occ, ox, oy), unused occluders 0. */
#define FT_TILE_FLOATS (1 + FT_N_SEG * (5 + 2 * FT_MAX_OCC))
__kernel void ft_probe_tile(__global const float *hs, const int n_h, const float p0,
                            const float p1, __global float *out)
{
    int i = get_global_id(0);
    if (i >= n_h)
        return;
    __global float *o = out + i * FT_TILE_FLOATS;
    *o++ = ft_tile_period(hs[i], p0, p1);
    for (int j = 0; j < FT_N_SEG; ++j) {
        float c[4] = {0.0f, 0.0f, 0.0f, 0.0f}, ox[FT_MAX_OCC], oy[FT_MAX_OCC];
        for (int k = 0; k < FT_MAX_OCC; ++k)
            ox[k] = oy[k] = 0.0f;
        int n_occ;
        if (j < FT_N_ARCS)
            n_occ = ft_tile_arc(j, hs[i], p0, p1, &c[0], &c[1], &c[2], &c[3], ox, oy);
#if FT_N_FLOORS
        else
            n_occ = ft_tile_floor(j - FT_N_ARCS, hs[i], p0, p1, &c[0], &c[1], ox, oy);
#endif
        for (int k = 0; k < 4; ++k)
            *o++ = c[k];
        *o++ = (float)n_occ;
        for (int k = 0; k < FT_MAX_OCC; ++k)
            *o++ = ox[k];
        for (int k = 0; k < FT_MAX_OCC; ++k)
            *o++ = oy[k];
    }
}
#endif /* FT_W == 1 */

/* ---- the main pass: FT_W consecutive φ_E of one (H, φ_L) row, all (θ_L, θ_V) pairs, per item */
#ifndef FT_SETUP_ONLY /* the setup program (fibertab/tabulate/fast.py) holds the passes above only */

#if FT_OUT_HALF
typedef half ft_out_t;
#define ft_put(v, i, p) vstore_half_rte((v), (i), (p))
#else
typedef float ft_out_t;
#define ft_put(v, i, p) ((p)[i] = (v))
#endif

#if FT_W == 1
#define ft_put_vec(v, i, p) ft_put((v), (i), (p))
#define ft_reverse(v) (v)
#else
#if FT_OUT_HALF
#define ft_put_vec(v, i, p) FT_CAT(vstore_half, FT_CAT(FT_W, _rte))((v), 0, (p) + (i))
#else
#define ft_put_vec(v, i, p) ft_storeg((v), (p) + (i))
#endif
#if FT_W == 2
#define ft_reverse(v) __builtin_shufflevector((v), (v), 1, 0)
#elif FT_W == 4
#define ft_reverse(v) __builtin_shufflevector((v), (v), 3, 2, 1, 0)
#elif FT_W == 8
#define ft_reverse(v) __builtin_shufflevector((v), (v), 7, 6, 5, 4, 3, 2, 1, 0)
#else
#define ft_reverse(v) __builtin_shufflevector((v), (v), 15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0)
#endif
#endif

/* Store one vector of values, lanes = consecutive φ_E of one (H, θ_L, θ_V, φ_L) row, at cell
 * base and, mirrored B → −B (φ_E reversed), at mbase + lanes − 1 − k. */
FT_INLINE void ft_put_row(ft_f v, int lanes, long base, long mbase, __global ft_out_t *out)
{
    if (lanes == FT_W) {
        ft_put_vec(v, base, out);
        if (mbase >= 0)
            ft_put_vec(ft_reverse(v), mbase, out);
        return;
    }
    float r[FT_W];
    ft_store(v, r);
    for (int k = 0; k < lanes; ++k) {
        ft_put(r[k], base + k, out);
        if (mbase >= 0)
            ft_put(r[k], mbase + lanes - 1 - k, out);
    }
}

/* The stored quantity (ft_entry.h's ft_quantity, with 1/cos φ_L from the triple) of one cell
 * vector, at cell to + po and its mirror images (tm: B → −B, pm: T → −T; −1 where none). */
FT_INLINE void ft_put_cell(ft_f i_d, ft_f i_s, float rho_l, int brdf, ft_f inv_cl, int lanes,
                           long to, long tm, long po, long pm, __global ft_out_t *out_d,
                           __global ft_out_t *out_s)
{
    i_d = ft_vmin(ft_vmax(i_d, 0.0f), 1.0f);
#ifndef FT_COUNT_NODES
    i_s = ft_vmin(ft_vmax(i_s, 0.0f), 1.0f);
#endif
    if (brdf) {
        ft_f inv = inv_cl / rho_l;
        i_d *= inv;
        i_s *= inv;
    }
    ft_put_row(i_d, lanes, to + po, tm >= 0 ? tm + po : -1, out_d);
    ft_put_row(i_s, lanes, to + po, tm >= 0 ? tm + po : -1, out_s);
    if (pm >= 0) {
        ft_put_row(i_d, lanes, to + pm, tm >= 0 ? tm + pm : -1, out_d);
        ft_put_row(i_s, lanes, to + pm, tm >= 0 ? tm + pm : -1, out_s);
    }
}

/* FT_W consecutive φ_E (the lanes; dimension 0: block of the row) of one (H, φ_L) row of
 * triples (dimension 1: row r of this batch, triples t = r·n_pe + i_pe, whose setup is row t of
 * hdr and n_nodes, and t0 + t of the table), over all n_pair (θ_L, θ_V) pairs. Pair data
 * (host, float64 rounded to float), FT_PAIR floats each at the slots FT_P_* (θ_L, θ_V, sin and
 * cos of both, x0 = 2 sin²((θ_L + θ_V)/2) = 1 − cos(θ_L + θ_V), A2 = 2 cos θ_L cos θ_V, and
 * for models without a profile the pair's diffuse). A value goes to
 * cell tri_off + pair_off and, where the mirrors exist (offset ≥ 0), to tri_moff (B → −B)
 * and pair_moff (T → −T) combined with either: whole vectors, in storage order. With the
 * shared nodes, whose sum depends on (θ_L, θ_V) only through x0 and A2, both symmetric in
 * θ_L ↔ θ_V, a pair may also stand for its swap (θ_V, θ_L) where the θ axes are the same:
 * pair_off2 ≥ 0 (and pair_moff2) place it, with ρ_L = pair_rho2 for its own factors.
 *
 * `shared` (shared nodes or per-cell quadrature) and the power's `mode` (−1: the block's) are
 * constants of each entry point below (ft_tabulate_fast_*, ft_tabulate_cells), so that each
 * compiles to the loop it runs; everything else comes from the argument block. */
FT_INLINE void ft_tabulate_main(__global const float *pair_f, __global const long *pair_off,
                                __global const long *pair_moff, __global const float *pair_rho2,
                                __global const long *pair_off2, __global const long *pair_moff2,
                                const int n_pair, __global const long *tri_off,
                                __global const long *tri_moff, const int t0, const int n_pe,
                                __global const float *hdr, __global const float *node_s2,
                                __global const float *node_w, __global const int *n_nodes,
                                __constant const float *args, __global ft_out_t *out_d,
                                __global ft_out_t *out_s, const int shared, const int mode)
{
    const int pe0 = get_global_id(0) * FT_W, row = get_global_id(1);
    if (pe0 >= n_pe)
        return;
    ft_args a = ft_unpack(args);
    if (mode >= 0) /* else the block's own (the per-cell kernel, where the power is a small part) */
        a.mode = mode;
    a.shared = shared;
    const int brdf = a.brdf, spec_cos = a.spec_cos, k_max = a.k_max;
    const int lanes = min(FT_W, n_pe - pe0);
    const int t_first = row * n_pe + pe0; /* this batch's triple of lane 0 */
    /* per lane: the triple's header values; the nodes of the lanes' longest list */
    float jn[FT_W], inv_cl[FT_W], phe[FT_W], inv_den[FT_W], fl[FT_W], seg[2 * FT_N_ARCS + 1][FT_W];
    int n_k = 0;
    for (int k = 0; k < FT_W; ++k) {
        int t = t_first + min(k, lanes - 1);
        __global const float *h = hdr + (long)t * FT_HDR;
        jn[k] = h[FT_H_JN];
        inv_cl[k] = h[FT_H_INV_CL];
        phe[k] = h[FT_H_PHI_E];
        inv_den[k] = h[FT_H_INV_DEN];
        fl[k] = h[FT_H_FLOOR];
        for (int j = 0; j < 2 * FT_N_ARCS; ++j)
            seg[j][k] = h[FT_H_SEG + j];
        n_k = max(n_k, n_nodes[t]);
    }
    const ft_f jn_v = ft_load(jn);
    const ft_f inv_cl_v = ft_load(inv_cl);
    const float phi_l = hdr[(long)t_first * FT_HDR + FT_H_PHI_L];
    __global const float *s2 = node_s2 + ((long)row * k_max) * n_pe + pe0;
    __global const float *wt = node_w + ((long)row * k_max) * n_pe + pe0;
    float s_min[FT_K_CAP]; /* node k's smallest s over the lanes */
    if (shared) {
        for (int k = 0; k < n_k; ++k) {
            float m = s2[k * n_pe];
            for (int l = 1; l < lanes; ++l)
                m = m < s2[k * n_pe + l] ? m : s2[k * n_pe + l];
            s_min[k] = m;
        }
    }
    const long to = tri_off[t0 + t_first];
    const long tm = tri_moff[t0 + t_first + lanes - 1];

    for (int q = 0; q < n_pair; ++q) {
        __global const float *pf = pair_f + FT_PAIR * q;
        const float rho_l = pf[FT_P_RHO_L], x0 = pf[FT_P_X0], a2 = pf[FT_P_A2];
        ft_f i_d, i_s = 0.0f;
#if FT_N_ARCS == 0
        /* no profile ((2.1), (2.2)): the pair alone; the host stores the diffuse in its slot */
        i_d = (ft_f)pf[FT_P_DIFFUSE];
        i_s = (ft_f)(x0 < 1.0f ? ft_powx(&a, (ft_f)x0) : (ft_f)0.0f);
#else
        i_d = rho_l * jn_v;
        if (shared) {
            /* the nodes are sorted by s = sin²(φ − φ*): stop at the first past every lane's
             * support s < (1 − x0)/A2 (for x0 ≥ 1, at once) */
            const float support = (1.0f - x0) / a2;
            int k = 0;
            for (; k < n_k && s_min[k] < support; ++k)
                i_s = ft_fma(ft_powx(&a, ft_fma(a2, ft_loadg(s2 + k * n_pe), x0)), ft_loadg(wt + k * n_pe), i_s);
#ifdef FT_COUNT_NODES /* bench/bench_speed.py: the nodes each cell evaluated, instead of I_s */
            i_s = (ft_f)(float)k;
#endif
            const long q2 = pair_off2[q];
            if (q2 >= 0) { /* the swapped pair (θ_V, θ_L): the same sum, its own ρ_L */
                const float rho2 = pair_rho2[q];
                const ft_f i_s2 = spec_cos ? i_s * rho2 : i_s;
                ft_put_cell(rho2 * jn_v, i_s2, rho2, brdf, inv_cl_v, lanes, to, tm, q2, pair_moff2[q], out_d, out_s);
            }
            if (spec_cos)
                i_s *= rho_l;
        } else {
            ft_dirs d;
            d.theta_l = pf[FT_P_THETA_L];
            d.theta_v = pf[FT_P_THETA_V];
            d.phi_l = phi_l;
            d.phi_e = ft_load(phe);
            d.l_t = pf[FT_P_L_T];
            d.rho_l = rho_l;
            d.v_t = pf[FT_P_V_T];
            d.rho_v = pf[FT_P_RHO_V];
            ft_lobe lb = ft_make_lobe(&d, &a);
            for (int j = 0; j < FT_N_ARCS; ++j)
                i_s += ft_spec_integral(&lb, &d, ft_load(seg[2 * j]), ft_load(seg[2 * j + 1]));
            i_s *= ft_load(inv_den);
#if FT_N_FLOORS
            ft_f s0 = ft_lobe_at(&lb, -lb.peak) * cos(d.phi_e) * ft_load(fl);
            if (spec_cos)
                s0 *= rho_l * cos(d.phi_l);
            i_s += s0;
#endif
        }
#endif
        ft_put_cell(i_d, i_s, rho_l, brdf, inv_cl_v, lanes, to, tm, pair_off[q], pair_moff[q], out_d, out_s);
    }
}

/* The entry points: shared nodes with each of the power's three ways (fibertab.h ft_powx), and
 * the per-cell quadrature, which takes the way from the argument block (fibertab/tabulate/fast.py
 * fast_plan picks the kernel). PoCL compiles a kernel on its first launch, so a table compiles
 * only the one it uses. */
#define FT_MAIN_ENTRY(name, shared, mode)                                                        \
    __kernel void name(__global const float *pair_f, __global const long *pair_off,             \
                       __global const long *pair_moff, __global const float *pair_rho2,         \
                       __global const long *pair_off2, __global const long *pair_moff2,         \
                       const int n_pair, __global const long *tri_off,                          \
                       __global const long *tri_moff, const int t0, const int n_pe,             \
                       __global const float *hdr, __global const float *node_s2,                \
                       __global const float *node_w, __global const int *n_nodes,               \
                       __constant const float *args, __global ft_out_t *out_d,                  \
                       __global ft_out_t *out_s)                                                \
    {                                                                                           \
        ft_tabulate_main(pair_f, pair_off, pair_moff, pair_rho2, pair_off2, pair_moff2, n_pair, \
                         tri_off, tri_moff, t0, n_pe, hdr, node_s2, node_w, n_nodes, args,      \
                         out_d, out_s, shared, mode);                                           \
    }
FT_MAIN_ENTRY(ft_tabulate_fast_int, 1, 0)
FT_MAIN_ENTRY(ft_tabulate_fast_real, 1, 1)
FT_MAIN_ENTRY(ft_tabulate_fast_big, 1, 2)
#if FT_N_ARCS
FT_MAIN_ENTRY(ft_tabulate_cells, 0, -1)
#endif
#endif /* FT_SETUP_ONLY */

#endif /* FT_FAST */
#endif /* FT_TAB_H */
