/* hast2006.cl: Hast's varying topology, MODEL.md §5. Twin of fibertab/models/hast2006.py.
 * H: the height the high fibres have climbed, in [0, √3].
 *
 * The tile (its period and arcs) for both the direct kernel (ft_entry.h ft_model) and the
 * tabulation kernels (ft_tab.h); its sizes FT_N_ARCS = 2, FT_MAX_OCC = 4 come from the host
 * (Hast2006.tile_segments, tile_occluders). */
#include "fibertab.h"

/* (5): H = 2 sin β; low fibres at (2ka, 0), high ones at ((2k+1)a, H), a = 2 cos β; P = 2a */
FT_INLINE ft_f ft_tile_period(ft_f H, float p0, float p1)
{
    H = clamp(H, 0.0f, FT_SQRT3);
    return 2.0f * sqrt(fmax(0.0f, 4.0f - H * H));
}

/* arc j (0: the low fibre (0, 0), exposed |φ| ≤ π/2 − β, hidden by high(±a); 1: the high fibre
 * (a, H), exposed |φ| ≤ π/2 + β, hidden by low(0), low(2a), high(−a), high(3a)): centre,
 * exposed range and occluders */
FT_INLINE int ft_tile_arc(int j, ft_f H, float p0, float p1, ft_f *cx, ft_f *cy, ft_f *lo,
                          ft_f *hi, ft_f *ox, ft_f *oy)
{
    H = clamp(H, 0.0f, FT_SQRT3);
    ft_f beta = asin(0.5f * H);
    ft_f a = sqrt(fmax(0.0f, 4.0f - H * H));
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
#include "ft_factored.h"
