/* poulin1990.cl: Poulin–Fournier cylinders on a floor, MODEL.md §3–§4.
 * Twin of fibertab/models/poulin1990.py. p0: spacing d ≥ 2, p1: axis height h ∈ (−1, 1]. */
#include "fibertab.h"

void ft_model(float theta_l, float phi_l, float theta_v, float phi_e, float H,
              float n, float p0, float p1, float *i_d, float *i_s)
{
    float d_sp = p0, h = p1;
    ft_dirs d = ft_make_dirs(theta_l, phi_l, theta_v, phi_e);
    ft_lobe lb = ft_make_lobe(&d, n);
    float J = 0.0f, S = 0.0f;

    /* cylinder 0, exposed where cos φ > −h, hidden by its neighbours at ±d */
    float top = acos(-h);
    float2 occ_cyl[2] = {(float2)(-d_sp, h), (float2)(d_sp, h)};
    ft_arc_terms((float2)(0.0f, h), -top, top, occ_cyl, 2, &d, &lb, &J, &S);

    /* the floor x ∈ [w, d − w] between cylinders 0 and d; its normal is N (φ = 0) */
    float w = sqrt(fmax(0.0f, 1.0f - h * h));
    if (d_sp - 2.0f * w > 0.0f) {
        float2 occ_floor[2] = {(float2)(0.0f, h), (float2)(d_sp, h)};
        float av, bv, al, bl;
        ft_visible_floor(w, d_sp - w, occ_floor, 2, d.phi_e, &av, &bv);
        ft_visible_floor(w, d_sp - w, occ_floor, 2, d.phi_l, &al, &bl);
        float len = fmax(0.0f, fmin(bv, bl) - fmax(av, al));
        if (len > 0.0f) {
            float cl = cos(phi_l), ce = cos(phi_e);
            J += cl * ce * len;
            float s0 = ft_lobe_at(&lb, -lb.peak) * ce;
#if FT_SPEC_COS
            s0 *= d.rho_l * cl;
#endif
            S += s0 * len;
        }
    }

    float den = d_sp * cos(phi_e);
    *i_d = d.rho_l * J / den;
    *i_s = S / den;
}

#include "ft_entry.h"
