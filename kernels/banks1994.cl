/* banks1994.cl: Banks' fast method, MODEL.md §2. Twin of fibertab/models/banks1994.py.
 * p0: the diffuse compensation exponent (1 = off). */
#include "fibertab.h"

void ft_model(float theta_l, float phi_l, float theta_v, float phi_e, float H,
              float n, float p0, float p1, float *i_d, float *i_s)
{
    ft_dirs d = ft_make_dirs(theta_l, phi_l, theta_v, phi_e);
    /* (2.1) I_d = ρ_L^p */
    *i_d = p0 == 1.0f ? d.rho_l : powr(d.rho_l, p0);
    /* (2.2) I_s = max(0, ρ_L ρ_V − L_T V_T)^n */
    float base = d.rho_l * d.rho_v - d.l_t * d.v_t;
    *i_s = base > 0.0f ? powr(base, n) : 0.0f;
}

#include "ft_entry.h"
