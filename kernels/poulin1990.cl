/* poulin1990.cl: Poulin–Fournier cylinders on a floor, MODEL.md §3–§4.
 * Twin of fibertab/models/poulin1990.py. p0: spacing d ≥ 2, p1: axis height h ∈ (−1, 1].
 *
 * The tile (cylinder 0 and the floor to its right) for both the direct kernel (ft_entry.h
 * ft_model) and the tabulation kernels (ft_tab.h); its sizes FT_N_ARCS = 1, FT_N_FLOORS = 1,
 * FT_MAX_OCC = 2 come from the host (Poulin1990.tile_segments, tile_occluders). */
#include "fibertab.h"

FT_INLINE ft_f ft_tile_period(ft_f H, float p0, float p1)
{
    return (ft_f)p0;
}

/* cylinder 0 at (0, h), exposed where cos φ > −h, hidden by its neighbours at ±d */
FT_INLINE int ft_tile_arc(int j, ft_f H, float p0, float p1, ft_f *cx, ft_f *cy, ft_f *lo,
                          ft_f *hi, ft_f *ox, ft_f *oy)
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

/* the floor x ∈ [w, d − w] between cylinders 0 and d (w the half-chord at floor level); empty
 * (x1 ≤ x0) where the cylinders touch it edge to edge */
FT_INLINE int ft_tile_floor(int j, ft_f H, float p0, float p1, ft_f *x0, ft_f *x1, ft_f *ox,
                            ft_f *oy)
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
#include "ft_factored.h"
