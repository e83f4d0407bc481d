/* hast2006.cl: Hast's varying topology, MODEL.md §5. Twin of fibertab/models/hast2006.py.
 * H: the height the high fibres have climbed, in [0, √3]. */
#include "fibertab.h"

void ft_model(ft_f theta_l, ft_f phi_l, ft_f theta_v, ft_f phi_e, ft_f H,
              const ft_args *arg, ft_f *i_d, ft_f *i_s)
{
    ft_dirs d = ft_make_dirs(theta_l, phi_l, theta_v, phi_e);
    ft_lobe lb = ft_make_lobe(&d, arg);

    /* (5): H = 2 sin β; low fibres at (2ka, 0), high ones at ((2k+1)a, H), a = 2 cos β */
    H = clamp(H, 0.0f, FT_SQRT3);
    ft_f beta = asin(0.5f * H);
    ft_f a = sqrt(fmax(0.0f, 4.0f - H * H));
    ft_f J = 0.0f, S = 0.0f;

    /* low fibre (0, 0): exposed |φ| ≤ π/2 − β, hidden by high(±a) */
    ft_f lox[2] = {-a, a}, loy[2] = {H, H};
    ft_arc_terms(0.0f, 0.0f, -(FT_HALF_PI - beta), FT_HALF_PI - beta, lox, loy, 2, &d, &lb, &J, &S);

    /* high fibre (a, H): exposed |φ| ≤ π/2 + β, hidden by low(0), low(2a), high(−a), high(3a) */
    ft_f hix[4] = {0.0f, 2.0f * a, -a, 3.0f * a}, hiy[4] = {0.0f, 0.0f, H, H};
    ft_arc_terms(a, H, -(FT_HALF_PI + beta), FT_HALF_PI + beta, hix, hiy, 4, &d, &lb, &J, &S);

    /* normalised by the projected width P cos φ_E, P = 2a (3.2) */
    ft_f den = 2.0f * a * cos(phi_e);
    *i_d = d.rho_l * J / den;
    *i_s = S / den;
}

/* The tile for the tabulation kernels (ft_tab.h), in scalars: its period and its arcs. */

FT_INLINE float ft_tile_period(float H, float p0, float p1)
{
    H = clamp(H, 0.0f, FT_SQRT3);
    return 2.0f * sqrt(fmax(0.0f, 4.0f - H * H));
}

/* arc j (0: low fibre, 1: high fibre): centre, exposed range and occluders, as ft_model */
FT_INLINE int ft_tile_arc(int j, float H, float p0, float p1, float *cx, float *cy, float *lo,
                       float *hi, float *ox, float *oy)
{
    H = clamp(H, 0.0f, FT_SQRT3);
    float beta = asin(0.5f * H);
    float a = sqrt(fmax(0.0f, 4.0f - H * H));
    if (j == 0) {
        *cx = 0.0f;
        *cy = 0.0f;
        *lo = -(FT_HALF_PI - beta);
        *hi = FT_HALF_PI - beta;
        ox[0] = -a; oy[0] = H;
        ox[1] = a;  oy[1] = H;
        return 2;
    }
    *cx = a;
    *cy = H;
    *lo = -(FT_HALF_PI + beta);
    *hi = FT_HALF_PI + beta;
    ox[0] = 0.0f;     oy[0] = 0.0f;
    ox[1] = 2.0f * a; oy[1] = 0.0f;
    ox[2] = -a;       oy[2] = H;
    ox[3] = 3.0f * a; oy[3] = H;
    return 4;
}

#include "ft_entry.h"
#include "ft_tab.h"
