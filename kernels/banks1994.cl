/* banks1994.cl: Banks' fast method, MODEL.md §2. Twin of fibertab/models/banks1994.py.
 * p0: the diffuse compensation exponent (1 = off). */
#include "fibertab.h"

#define FT_OWN_MODEL 1 /* no profile to integrate: the direct kernel's ft_model is this one */
void ft_model(ft_f theta_l, ft_f phi_l, ft_f theta_v, ft_f phi_e, ft_f H,
              const ft_args *arg, ft_f *i_d, ft_f *i_s)
{
    ft_dirs d = ft_make_dirs(theta_l, phi_l, theta_v, phi_e);
    /* (2.1) I_d = ρ_L^p */
    const float p0 = arg->p0;
    *i_d = p0 == 1.0f ? d.rho_l : exp(p0 * log(d.rho_l));
    /* (2.2) I_s = max(0, ρ_L ρ_V − L_T V_T)^n = max(0, 1 − x)^n, x = 2 sin²((θ_L + θ_V)/2) */
    ft_f sh = sin(0.5f * (theta_l + theta_v));
    ft_f x = 2.0f * sh * sh;
    *i_s = select((ft_f)0.0f, exp(arg->n * log1p(-fmin(x, 0.99999994f))), x < 1.0f);
}

/* For the tabulation kernels (ft_tab.h): no tile (FT_N_ARCS = 0 from the host); each value
 * depends on (θ_L, θ_V) alone. */
FT_INLINE ft_f ft_tile_period(ft_f H, float p0, float p1)
{
    return (ft_f)1.0f;
}

FT_INLINE int ft_tile_arc(int j, ft_f H, float p0, float p1, ft_f *cx, ft_f *cy, ft_f *lo,
                          ft_f *hi, ft_f *ox, ft_f *oy)
{
    return 0;
}

#include "ft_entry.h"
#include "ft_tab.h"
