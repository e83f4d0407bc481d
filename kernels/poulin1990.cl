/* poulin1990.cl: Poulin–Fournier cylinders on a floor, MODEL.md §3–§4.
 * Twin of fibertab/models/poulin1990.py. p0: spacing d ≥ 2, p1: axis height h ∈ (−1, 1]. */
#include "fibertab.h"

void ft_model(ft_f theta_l, ft_f phi_l, ft_f theta_v, ft_f phi_e, ft_f H,
              const ft_args *arg, ft_f *i_d, ft_f *i_s)
{
    float d_sp = arg->p0, h = arg->p1;
    ft_dirs d = ft_make_dirs(theta_l, phi_l, theta_v, phi_e);
    ft_lobe lb = ft_make_lobe(&d, arg);
    ft_f J = 0.0f, S = 0.0f;

    /* cylinder 0, exposed where cos φ > −h, hidden by its neighbours at ±d */
    float top = acos(-h);
    ft_f ox[2] = {-d_sp, d_sp}, oy[2] = {h, h};
    ft_arc_terms(0.0f, h, -top, top, ox, oy, 2, &d, &lb, &J, &S);

    /* the floor x ∈ [w, d − w] between cylinders 0 and d; its normal is N (φ = 0) */
    float w = sqrt(fmax(0.0f, 1.0f - h * h));
    if (d_sp - 2.0f * w > 0.0f) {
        float fx[2] = {0.0f, d_sp}, fy[2] = {h, h};
        ft_f av, bv, al, bl;
        ft_visible_floor(w, d_sp - w, fx, fy, 2, d.phi_e, &av, &bv);
        ft_visible_floor(w, d_sp - w, fx, fy, 2, d.phi_l, &al, &bl);
        ft_f len = fmax(0.0f, fmin(bv, bl) - fmax(av, al));
        ft_f cl = cos(phi_l), ce = cos(phi_e);
        J += cl * ce * len;
        ft_f s0 = ft_lobe_at(&lb, -lb.peak) * ce;
        if (arg->spec_cos)
            s0 *= d.rho_l * cl;
        S += s0 * len;
    }

    ft_f den = d_sp * cos(phi_e);
    *i_d = d.rho_l * J / den;
    *i_s = S / den;
}

/* The tile for the tabulation kernels (ft_tab.h): cylinder 0 and the floor to its right. */

FT_INLINE float ft_tile_period(float H, float p0, float p1)
{
    return p0;
}

FT_INLINE int ft_tile_arc(int j, float H, float p0, float p1, float *cx, float *cy, float *lo,
                       float *hi, float *ox, float *oy)
{
    float top = acos(-p1);
    *cx = 0.0f;
    *cy = p1;
    *lo = -top;
    *hi = top;
    ox[0] = -p0; oy[0] = p1;
    ox[1] = p0;  oy[1] = p1;
    return 2;
}

/* the floor x ∈ [w, d − w]; empty (x1 ≤ x0) where the cylinders touch it edge to edge */
FT_INLINE int ft_tile_floor(int j, float H, float p0, float p1, float *x0, float *x1, float *ox,
                         float *oy)
{
    float w = sqrt(fmax(0.0f, 1.0f - p1 * p1));
    *x0 = w;
    *x1 = p0 - 2.0f * w > 0.0f ? p0 - w : w;
    ox[0] = 0.0f; oy[0] = p1;
    ox[1] = p0;   oy[1] = p1;
    return 2;
}

#include "ft_entry.h"
#include "ft_tab.h"
