/* ft_entry.h: the kernels every model program exposes, written once.
 *
 * A model's .cl file defines its tile, one period of the profile, once for every kernel:
 *     ft_f ft_tile_period(ft_f H, float p0, float p1)              the period P
 *     int ft_tile_arc(int j, ft_f H, float p0, float p1, ...)      arc j < FT_N_ARCS: centre,
 *                                                                 exposed range, occluders
 *     int ft_tile_floor(int j, ft_f H, float p0, float p1, ...)    floor j < FT_N_FLOORS
 * from which ft_model below integrates the intensities (I_d, I_s) of MODEL.md §7 for FT_W
 * cells at once (arg: the run-time arguments, fibertab.h ft_args); a model without a profile
 * defines FT_OWN_MODEL and its own
 *     void ft_model(ft_f theta_l, ft_f phi_l, ft_f theta_v, ft_f phi_e, ft_f H,
 *                   const ft_args *arg, ft_f *i_d, ft_f *i_s)
 * Then it includes this file. Each work item handles FT_W consecutive cells (or points).
 */
#ifndef FT_ENTRY_H
#define FT_ENTRY_H

#ifndef FT_OWN_MODEL
/* (3.2)–(3.6): the tile's visible-and-lit arcs (diffuse (3.4) and specular) and floor
 * segments (normal N: cos φ_L cos φ_E, and the lobe at φ = 0), over P cos φ_E. */
void ft_model(ft_f theta_l, ft_f phi_l, ft_f theta_v, ft_f phi_e, ft_f H,
              const ft_args *arg, ft_f *i_d, ft_f *i_s)
{
    ft_dirs d = ft_make_dirs(theta_l, phi_l, theta_v, phi_e);
    ft_lobe lb = ft_make_lobe(&d, arg);
    ft_f J = 0.0f, S = 0.0f;
    for (int j = 0; j < FT_N_ARCS; ++j) {
        ft_f cx, cy, lo, hi, ox[FT_MAX_OCC], oy[FT_MAX_OCC];
        int n_occ = ft_tile_arc(j, H, arg->p0, arg->p1, &cx, &cy, &lo, &hi, ox, oy);
        ft_arc_terms(cx, cy, lo, hi, ox, oy, n_occ, &d, &lb, &J, &S);
    }
#if FT_N_FLOORS
    for (int j = 0; j < FT_N_FLOORS; ++j) {
        ft_f x0, x1, ox[FT_MAX_OCC], oy[FT_MAX_OCC], av, bv, al, bl;
        int n_occ = ft_tile_floor(j, H, arg->p0, arg->p1, &x0, &x1, ox, oy);
        ft_visible_floor(x0, x1, ox, oy, n_occ, d.phi_e, &av, &bv);
        ft_visible_floor(x0, x1, ox, oy, n_occ, d.phi_l, &al, &bl);
        ft_f len = fmax(0.0f, fmin(bv, bl) - fmax(av, al));
        ft_f cl = cos(phi_l), ce = cos(phi_e);
        J += cl * ce * len;
        ft_f s0 = ft_lobe_at(&lb, -lb.peak) * ce;
        if (arg->spec_cos)
            s0 *= d.rho_l * cl;
        S += s0 * len;
    }
#endif
    ft_f den = ft_tile_period(H, arg->p0, arg->p1) * cos(phi_e);
    *i_d = d.rho_l * J / den;
    *i_s = S / den;
}
#endif

/* intensity → stored quantity: f = I / (N·L) with N·L = cos θ_L cos φ_L (§7).
 * The intensities are bounded by [0, 1] exactly (a normalised average of n·L ≤ ρ_L ≤ 1 and
 * of S ≤ 1); float32 rounding near grazing views can step a few 1e-6 past that, so clamp. */
FT_INLINE void ft_quantity(const ft_args *a, ft_f theta_l, ft_f phi_l, ft_f *i_d, ft_f *i_s)
{
    *i_d = clamp(*i_d, 0.0f, 1.0f);
    *i_s = clamp(*i_s, 0.0f, 1.0f);
    if (a->brdf) {
        ft_f inv = 1.0f / (cos(theta_l) * cos(phi_l));
        *i_d *= inv;
        *i_s *= inv;
    }
}

/* Store the lanes of this work item that lie before `count`. */
FT_INLINE void ft_write(ft_f i_d, ft_f i_s, int first, int count, __global float *out_d,
                     __global float *out_s)
{
    float rd[FT_W], rs[FT_W];
    ft_store(i_d, rd);
    ft_store(i_s, rs);
    for (int k = 0; k < FT_W && first + k < count; ++k) {
        out_d[first + k] = rd[k];
        out_s[first + k] = rs[k];
    }
}

#ifndef FT_FAST /* the direct programs; the fast ones (ft_tab.h) have kernels of their own */
/* Cells are numbered in storage order (H, θ_L, θ_V, φ_L, φ_E), φ_E fastest; work item gid
 * computes cells offset + gid·FT_W + k, k < FT_W, of which the first `count` are stored. */
__kernel void ft_tabulate(__constant float *th_l, __constant float *ph_l,
                          __constant float *th_v, __constant float *ph_e,
                          __constant float *hs,
                          const int n_th_l, const int n_ph_l, const int n_th_v,
                          const int n_ph_e, const long offset, const int count,
                          __constant const float *args,
                          __global float *out_d, __global float *out_s)
{
    int first = get_global_id(0) * FT_W;
    if (first >= count)
        return;
    float tl[FT_W], pl[FT_W], tv[FT_W], pe[FT_W], h[FT_W];
    for (int k = 0; k < FT_W; ++k) {
        long cell = offset + min(first + k, count - 1);
        int i_ph_e = (int)(cell % n_ph_e);
        cell /= n_ph_e;
        int i_ph_l = (int)(cell % n_ph_l);
        cell /= n_ph_l;
        int i_th_v = (int)(cell % n_th_v);
        cell /= n_th_v;
        int i_th_l = (int)(cell % n_th_l);
        int i_h = (int)(cell / n_th_l);
        tl[k] = th_l[i_th_l];
        pl[k] = ph_l[i_ph_l];
        tv[k] = th_v[i_th_v];
        pe[k] = ph_e[i_ph_e];
        h[k] = hs[i_h];
    }
    ft_f theta_l = ft_load(tl), phi_l = ft_load(pl);
    ft_f i_d, i_s;
    const ft_args a = ft_unpack(args);
    ft_model(theta_l, phi_l, ft_load(tv), ft_load(pe), ft_load(h), &a, &i_d, &i_s);
    ft_quantity(&a, theta_l, phi_l, &i_d, &i_s);
    ft_write(i_d, i_s, first, count, out_d, out_s);
}

/* The model at arbitrary points (for tests against the NumPy reference, and direct shading). */
__kernel void ft_evaluate(__global const float *th_l, __global const float *ph_l,
                          __global const float *th_v, __global const float *ph_e,
                          __global const float *hs, const int count,
                          __constant const float *args,
                          __global float *out_d, __global float *out_s)
{
    int first = get_global_id(0) * FT_W;
    if (first >= count)
        return;
    float tl[FT_W], pl[FT_W], tv[FT_W], pe[FT_W], h[FT_W];
    for (int k = 0; k < FT_W; ++k) {
        int i = min(first + k, count - 1);
        tl[k] = th_l[i];
        pl[k] = ph_l[i];
        tv[k] = th_v[i];
        pe[k] = ph_e[i];
        h[k] = hs[i];
    }
    ft_f theta_l = ft_load(tl), phi_l = ft_load(pl);
    ft_f i_d, i_s;
    const ft_args a = ft_unpack(args);
    ft_model(theta_l, phi_l, ft_load(tv), ft_load(pe), ft_load(h), &a, &i_d, &i_s);
    ft_quantity(&a, theta_l, phi_l, &i_d, &i_s);
    ft_write(i_d, i_s, first, count, out_d, out_s);
}

#endif /* FT_FAST */

#endif /* FT_ENTRY_H */
