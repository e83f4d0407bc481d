/* hast2006.cl: Hast's varying topology, MODEL.md §5. Twin of fibertab/models/hast2006.py.
 * H: the height the high fibres have climbed, in [0, √3]. */
#include "fibertab.h"

void ft_model(float theta_l, float phi_l, float theta_v, float phi_e, float H,
              float n, float p0, float p1, float *i_d, float *i_s)
{
    ft_dirs d = ft_make_dirs(theta_l, phi_l, theta_v, phi_e);
    ft_lobe lb = ft_make_lobe(&d, n);

    /* (5): H = 2 sin β; low fibres at (2ka, 0), high ones at ((2k+1)a, H), a = 2 cos β */
    H = clamp(H, 0.0f, FT_SQRT3);
    float beta = asin(0.5f * H);
    float a = sqrt(fmax(0.0f, 4.0f - H * H));
    float J = 0.0f, S = 0.0f;

    /* low fibre (0, 0): exposed |φ| ≤ π/2 − β, hidden by high(±a) */
    float2 occ_low[2] = {(float2)(-a, H), (float2)(a, H)};
    ft_arc_terms((float2)(0.0f, 0.0f), -(FT_HALF_PI - beta), FT_HALF_PI - beta,
                 occ_low, 2, &d, &lb, &J, &S);

    /* high fibre (a, H): exposed |φ| ≤ π/2 + β, hidden by low(0), low(2a), high(−a), high(3a) */
    float2 occ_high[4] = {(float2)(0.0f, 0.0f), (float2)(2.0f * a, 0.0f),
                          (float2)(-a, H), (float2)(3.0f * a, H)};
    ft_arc_terms((float2)(a, H), -(FT_HALF_PI + beta), FT_HALF_PI + beta,
                 occ_high, 4, &d, &lb, &J, &S);

    /* normalised by the projected width P cos φ_E, P = 2a (3.2) */
    float den = 2.0f * a * cos(phi_e);
    *i_d = d.rho_l * J / den;
    *i_s = S / den;
}

#include "ft_entry.h"
