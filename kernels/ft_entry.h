/* ft_entry.h: the kernels every model program exposes, written once.
 *
 * A model's .cl file defines
 *     void ft_model(float theta_l, float phi_l, float theta_v, float phi_e, float H,
 *                   float n, float p0, float p1, float *i_d, float *i_s)
 * returning the intensities (I_d, I_s) of MODEL.md §7, then includes this file.
 */
#ifndef FT_ENTRY_H
#define FT_ENTRY_H

/* intensity → stored quantity: f = I / (N·L) with N·L = cos θ_L cos φ_L (§7) */
inline void ft_store(float theta_l, float phi_l, float *i_d, float *i_s)
{
#if FT_BRDF
    float inv = 1.0f / (cos(theta_l) * cos(phi_l));
    *i_d *= inv;
    *i_s *= inv;
#endif
}

/* One cell of a table per work item. Cells are numbered in storage order
 * (H, θ_L, θ_V, φ_L, φ_E), φ_E fastest; the work item gid computes cell offset + gid. */
__kernel void ft_tabulate(__constant float *th_l, __constant float *ph_l,
                          __constant float *th_v, __constant float *ph_e,
                          __constant float *hs,
                          const int n_th_l, const int n_ph_l, const int n_th_v,
                          const int n_ph_e, const long offset, const int count,
                          const float n, const float p0, const float p1,
                          __global float *out_d, __global float *out_s)
{
    int gid = get_global_id(0);
    if (gid >= count)
        return;
    long cell = offset + gid;
    int i_ph_e = (int)(cell % n_ph_e);
    cell /= n_ph_e;
    int i_ph_l = (int)(cell % n_ph_l);
    cell /= n_ph_l;
    int i_th_v = (int)(cell % n_th_v);
    cell /= n_th_v;
    int i_th_l = (int)(cell % n_th_l);
    int i_h = (int)(cell / n_th_l);

    float theta_l = th_l[i_th_l], phi_l = ph_l[i_ph_l];
    float i_d, i_s;
    ft_model(theta_l, phi_l, th_v[i_th_v], ph_e[i_ph_e], hs[i_h], n, p0, p1, &i_d, &i_s);
    ft_store(theta_l, phi_l, &i_d, &i_s);
    out_d[gid] = i_d;
    out_s[gid] = i_s;
}

/* The model at arbitrary points (for tests against the NumPy reference, and direct shading). */
__kernel void ft_evaluate(__global const float *th_l, __global const float *ph_l,
                          __global const float *th_v, __global const float *ph_e,
                          __global const float *hs, const int count,
                          const float n, const float p0, const float p1,
                          __global float *out_d, __global float *out_s)
{
    int gid = get_global_id(0);
    if (gid >= count)
        return;
    float i_d, i_s;
    ft_model(th_l[gid], ph_l[gid], th_v[gid], ph_e[gid], hs[gid], n, p0, p1, &i_d, &i_s);
    ft_store(th_l[gid], ph_l[gid], &i_d, &i_s);
    out_d[gid] = i_d;
    out_s[gid] = i_s;
}

#endif /* FT_ENTRY_H */
