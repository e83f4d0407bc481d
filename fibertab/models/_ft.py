"""NumPy twins of the device helpers in ``kernels/fibertab.h`` (same names, float64, vectorised).

Everything here follows MODEL.md §3: the exact 2-D ray–circle visibility tests of §3.3 in closed
form, the diffuse antiderivative F of §3.4 and the specular lobes of §3.5, integrated with a
composite Gauss–Legendre rule that is refined around the lobe's peak.

All functions take arrays of one shape (one entry per evaluation) and return arrays of that shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

HALF_PI = 0.5 * np.pi
#: stands in for an infinite lobe width (exponent 0, or an empty support)
WIDE = 1e30

LOBE_PHONG = "phong"
LOBE_BLINN = "blinn"
LOBES = (LOBE_PHONG, LOBE_BLINN)


@dataclass(frozen=True)
class Dirs:
    """Fibre-frame quantities of one (L, V) pair, per evaluation (MODEL.md §1.2)."""

    theta_l: Array
    phi_l: Array
    theta_v: Array
    phi_e: Array

    @property
    def rho_l(self) -> Array:
        return np.cos(self.theta_l)

    @property
    def rho_v(self) -> Array:
        return np.cos(self.theta_v)

    @property
    def l_t(self) -> Array:
        return np.sin(self.theta_l)

    @property
    def v_t(self) -> Array:
        return np.sin(self.theta_v)


@dataclass(frozen=True)
class Arc:
    """An exposed arc φ ∈ [lo, hi] of the unit circle centred at (cx, cy), with its occluders."""

    cx: Array | float
    cy: Array | float
    lo: Array | float
    hi: Array | float
    occluders: Sequence[tuple[Array | float, Array | float]]


@dataclass(frozen=True)
class Floor:
    """A floor segment y = 0, x ∈ [x0, x1], normal N (Poulin–Fournier), with its occluders."""

    x0: Array | float
    x1: Array | float
    occluders: Sequence[tuple[Array | float, Array | float]]


def ft_visible_arc(arc: Arc, phi_w: Array) -> tuple[Array, Array]:
    """The φ-interval [a, b] of ``arc`` that faces the 2-D direction φ_w and is not occluded.

    MODEL.md (3.3): with ψ = φ − φ_w, circle c₁ occludes iff |Δ⊥ + sin ψ| < 1 and cos ψ < Δ∥.
    For circles that do not overlap, each occluded set is one ψ-interval that reaches an end of
    the facing range (−π/2, π/2), so the unoccluded set is one interval: the facing range cut
    from the left (Δ⊥ ≥ 0) or from the right (Δ⊥ < 0). b ≤ a means empty.
    """
    s, c = np.sin(phi_w), np.cos(phi_w)
    l_cut = np.full(np.shape(phi_w), -HALF_PI)
    r_cut = np.full(np.shape(phi_w), HALF_PI)
    for ox, oy in arc.occluders:
        dx, dy = arc.cx - ox, arc.cy - oy
        d_perp = dx * c - dy * s  # (c0 − c1)·û⊥, û⊥ = (cos φ_w, −sin φ_w)
        d_par = -(dx * s + dy * c)  # (c1 − c0)·û
        active = (np.abs(d_perp) < 2.0) & (d_par > 0.0)
        near = d_par < 1.0
        c_par = np.arccos(np.clip(d_par, -1.0, 1.0))
        left = d_perp >= 0.0
        # asin(±(1 − |Δ⊥|)) = ±(π/2 − 2 asin √(|Δ⊥|/2)), accurate where asin is steep
        t_abs = HALF_PI - 2.0 * np.arcsin(np.sqrt(np.clip(0.5 * np.abs(d_perp), 0.0, 1.0)))
        # Δ⊥ ≥ 0: occluded ψ ∈ (−π/2, min(asin(1 − Δ⊥), −acos Δ∥))
        e = np.where(near, np.minimum(t_abs, -c_par), t_abs)
        # Δ⊥ < 0: occluded ψ ∈ (max(asin(−1 − Δ⊥), acos Δ∥), π/2)
        st = np.where(near, np.maximum(-t_abs, c_par), -t_abs)
        l_cut = np.where(active & left, np.maximum(l_cut, e), l_cut)
        r_cut = np.where(active & ~left, np.minimum(r_cut, st), r_cut)
    a = np.maximum(arc.lo, phi_w + l_cut)
    b = np.minimum(arc.hi, phi_w + r_cut)
    return a, b


def ft_visible_floor(floor: Floor, phi_w: Array) -> tuple[Array, Array]:
    """The x-interval [a, b] of ``floor`` whose rays along φ_w miss every occluder.

    A floor point (x, 0) outside circle (X, Y) is occluded iff its ray passes within 1 of the
    centre, |(x − X) cos φ_w + Y sin φ_w| < 1, with the closest approach ahead,
    (x − X) sin φ_w < Y cos φ_w. The occluded set is one interval that reaches the end of the
    segment next to that circle (rays rise, and a ray that passes above a circle's cap leaves all
    rays from further away above it too), so each occluder cuts one end.
    """
    s, c = np.sin(phi_w), np.cos(phi_w)
    a = np.broadcast_to(np.asarray(floor.x0, dtype=np.float64), np.shape(phi_w)).copy()
    b = np.broadcast_to(np.asarray(floor.x1, dtype=np.float64), np.shape(phi_w)).copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        for ox, oy in floor.occluders:
            lo = ox - (oy * s + 1.0) / c
            hi = ox + (1.0 - oy * s) / c
            ahead = ox + oy * c / s
            hi = np.where(s > 0.0, np.minimum(hi, ahead), hi)
            lo = np.where(s < 0.0, np.maximum(lo, ahead), lo)
            empty = (hi <= lo) | ((s == 0.0) & (oy <= 0.0))
            cut_right = ~empty & (hi >= b)
            cut_left = ~empty & ~cut_right & (lo <= a)
            b = np.where(cut_right, np.minimum(b, lo), b)
            a = np.where(cut_left, np.maximum(a, hi), a)
    return a, b


def ft_F(phi: Array, phi_l: Array, phi_e: Array) -> Array:
    """Antiderivative of cos(φ − φ_L) cos(φ − φ_E) (MODEL.md §3.4)."""
    return 0.5 * phi * np.cos(phi_l - phi_e) + 0.25 * np.sin(2.0 * phi - phi_l - phi_e)


@dataclass(frozen=True)
class Lobe:
    """A specular lobe S(φ) = (1 − x(u))^n over the fibre normals n(φ), u = φ − peak.

    Written through x = 1 − base, computed without cancellation, so that high exponents keep
    their accuracy in float32 (the kernels use the same form):
    Phong x(u) = x₀ + 2A sin²u, Blinn x(u) = x₀ + 2A sin²(u/2).
    """

    kind: str
    exponent: float
    peak: Array  # φ of the maximum
    half_support: Array  # S = 0 for |φ − peak| ≥ half_support
    sigma: Array  # Gaussian width of the lobe near its peak
    amp: Array  # A
    x0: Array  # 1 − base at the peak

    def x(self, phi: Array) -> Array:
        u = phi - self.peak
        if self.kind == LOBE_PHONG:
            return self.x0 + 2.0 * self.amp * np.sin(u) ** 2
        return self.x0 + 2.0 * self.amp * np.sin(0.5 * u) ** 2

    def __call__(self, phi: Array) -> Array:
        x = self.x(phi)
        pos = x < 1.0
        return np.where(pos, np.exp(self.exponent * np.log1p(-np.where(pos, x, 0.0))), 0.0)


def ft_lobe(d: Dirs, kind: str, exponent: float) -> Lobe:
    """The per-normal lobe of MODEL.md §3.5 for the directions ``d``."""
    n = float(exponent)
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == LOBE_PHONG:
            # R(φ)·V = ρ_L ρ_V cos(2φ − φ_L − φ_E) − L_T V_T = cos(θ_L + θ_V) − 2 ρ_L ρ_V sin²u  (1.2)
            amp = d.rho_l * d.rho_v
            x0 = 2.0 * np.sin(0.5 * (d.theta_l + d.theta_v)) ** 2
            peak = 0.5 * (d.phi_l + d.phi_e)
            top = 1.0 - x0  # cos(θ_L + θ_V), the peak's base
            ratio = np.where(amp > 0.0, top / (2.0 * amp), 0.0)
            half = np.where(top > 0.0, np.arcsin(np.sqrt(np.clip(ratio, 0.0, 1.0))), 0.0)
            sigma = np.sqrt(np.maximum(top, 0.0) / (4.0 * n * amp)) if n > 0 else np.full_like(amp, WIDE)
        elif kind == LOBE_BLINN:
            # n(φ)·h = cos θ_h' cos(φ − φ_h), h = (L + V)/|L + V|
            h_t = d.l_t + d.v_t
            h_b = d.rho_l * np.sin(d.phi_l) + d.rho_v * np.sin(d.phi_e)
            h_n = d.rho_l * np.cos(d.phi_l) + d.rho_v * np.cos(d.phi_e)
            h_perp = np.hypot(h_b, h_n)
            h_len = np.sqrt(h_perp * h_perp + h_t * h_t)
            amp = h_perp / h_len
            x0 = h_t * h_t / (h_len * (h_len + h_perp))  # 1 − cos θ_h'
            peak = np.arctan2(h_b, h_n)
            half = np.full_like(amp, HALF_PI)
            sigma = np.full_like(amp, 1.0 / np.sqrt(n) if n > 0 else WIDE)
        else:
            raise ValueError(f"unknown lobe {kind!r}; choose one of {', '.join(LOBES)}")
    sigma = np.where(np.isfinite(sigma) & (sigma > 0.0), sigma, WIDE)
    return Lobe(kind, n, peak, half, sigma, amp, x0)


# Composite Gauss–Legendre rule for the reference: pieces at these multiples of the lobe width σ
# on each side of the peak (then on to the end of the support), 20 nodes each.
_REF_BREAKS = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, np.inf])
_REF_X, _REF_W = np.polynomial.legendre.leggauss(20)


def ft_spec_integral(
    lobe: Lobe, a: Array, b: Array, d: Dirs, spec_cos: bool,
    breaks: NDArray[np.float64] = _REF_BREAKS,
    nodes: tuple[NDArray[np.float64], NDArray[np.float64]] = (_REF_X, _REF_W),
) -> Array:
    """∫_a^b S(φ) cos(φ − φ_E) [ρ_L cos(φ − φ_L)] dφ (MODEL.md (3.6)), zero where b ≤ a.

    The interval is clipped to the lobe's support and split at its peak; each side is cut into
    pieces at ``breaks``·σ from the peak and every piece gets a Gauss–Legendre rule.
    """
    x, w = nodes
    total = np.zeros(np.shape(a))
    lo_sup = lobe.peak - lobe.half_support
    hi_sup = lobe.peak + lobe.half_support
    a = np.maximum(a, lo_sup)
    b = np.minimum(b, hi_sup)
    edges = breaks[None, :] * lobe.sigma[..., None]  # distance from the peak
    for sign in (1.0, -1.0):
        # this side, as distances u from the peak: [u0, u1]
        if sign > 0:
            u0 = np.maximum(a, lobe.peak) - lobe.peak
            u1 = b - lobe.peak
        else:
            u0 = lobe.peak - np.minimum(b, lobe.peak)
            u1 = lobe.peak - a
        u1 = np.maximum(u1, u0)
        e = np.clip(edges, u0[..., None], u1[..., None])
        lo, hi = e[..., :-1], e[..., 1:]
        half = 0.5 * (hi - lo)
        mid = 0.5 * (hi + lo)
        u = mid[..., None] + half[..., None] * x  # [..., piece, node]
        phi = lobe.peak[..., None, None] + sign * u
        g = _spec_integrand(lobe, phi, d, spec_cos)
        total += np.sum(half * np.sum(g * w, axis=-1), axis=-1)
    return total


def _spec_integrand(lobe: Lobe, phi: Array, d: Dirs, spec_cos: bool) -> Array:
    ext = (...,) + (None,) * (phi.ndim - np.ndim(d.phi_e))
    sub = Lobe(lobe.kind, lobe.exponent, lobe.peak[ext], lobe.half_support[ext],
               lobe.sigma[ext], lobe.amp[ext], lobe.x0[ext])
    g = sub(phi) * np.cos(phi - d.phi_e[ext])
    if spec_cos:
        g = g * d.rho_l[ext] * np.cos(phi - d.phi_l[ext])
    return g


def integrate_profile(
    d: Dirs, arcs: Sequence[Arc], floors: Sequence[Floor], period: Array,
    lobe_kind: str, exponent: float, spec_cos: bool,
) -> tuple[Array, Array]:
    """(I_d, I_s) of a periodic profile of arcs and floor segments (MODEL.md (3.1), (3.6)).

    Both are normalised by the projected width P cos φ_E of identity (3.2).
    """
    lobe = ft_lobe(d, lobe_kind, exponent)
    J = np.zeros(np.shape(d.phi_e))
    S = np.zeros(np.shape(d.phi_e))
    for arc in arcs:
        av, bv = ft_visible_arc(arc, d.phi_e)
        al, bl = ft_visible_arc(arc, d.phi_l)
        a, b = np.maximum(av, al), np.minimum(bv, bl)
        seen = b > a
        J += np.where(seen, ft_F(b, d.phi_l, d.phi_e) - ft_F(a, d.phi_l, d.phi_e), 0.0)
        S += np.where(seen, ft_spec_integral(lobe, a, b, d, spec_cos), 0.0)
    for floor in floors:
        av, bv = ft_visible_floor(floor, d.phi_e)
        al, bl = ft_visible_floor(floor, d.phi_l)
        length = np.maximum(0.0, np.minimum(bv, bl) - np.maximum(av, al))
        # floor normal is N, i.e. φ = 0
        J += np.cos(d.phi_l) * np.cos(d.phi_e) * length
        s0 = lobe(np.zeros_like(d.phi_e)) * np.cos(d.phi_e)
        if spec_cos:
            s0 = s0 * d.rho_l * np.cos(d.phi_l)
        S += s0 * length
    den = period * np.cos(d.phi_e)
    return d.rho_l * J / den, S / den


def integrate_factors(
    phi_l: Array, phi_e: Array, r: Array, arcs: Sequence[Arc], floors: Sequence[Floor],
    period: Array, exponent: float, spec_cos: bool,
) -> tuple[Array, Array]:
    """The θ-free factors (D, G) of a profile's Phong model (docs/MODEL.md §3.5, MODEL.md §8.5).

    D = J / (P cos φ_E), so that I_d = cos θ_L · D, and
    G(r) = Σ ∫_{𝒱∩𝓛} max(0, 1 − r sin²(φ − φ*))^n cos(φ − φ_E) [cos(φ − φ_L)] dφ / (P cos φ_E),
    so that I_s = c^n · G(r) [· cos θ_L with ``spec_cos``] for c = cos(θ_L + θ_V) > 0 and
    r = 2 cos θ_L cos θ_V / c. The lobe is the reference's Phong lobe with x₀ = 0 and 2A = r,
    integrated with the same composite rule; the floor (normal N) is the node φ = 0.
    """
    phi_l, phi_e, r = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (phi_l, phi_e, r)))
    shape = phi_l.shape
    phi_l, phi_e, r = (x.ravel() for x in (phi_l, phi_e, r))
    period = np.broadcast_to(np.asarray(period, dtype=np.float64), shape).ravel()
    zero = np.zeros_like(phi_l)
    d = Dirs(zero, phi_l, zero, phi_e)  # θ = 0: ρ_L = 1, so spec_cos' factor is cos(φ − φ_L) alone
    n = float(exponent)
    amp = 0.5 * r
    with np.errstate(divide="ignore", invalid="ignore"):
        half = np.where(r > 1.0, np.arcsin(np.sqrt(np.clip(1.0 / r, 0.0, 1.0))), HALF_PI)
        sigma = np.sqrt(1.0 / (2.0 * n * r)) if n > 0 else np.full_like(r, WIDE)
    sigma = np.where(np.isfinite(sigma) & (sigma > 0.0), np.minimum(sigma, WIDE), WIDE)
    lobe = Lobe(LOBE_PHONG, n, 0.5 * (phi_l + phi_e), half, sigma, amp, zero)
    J = np.zeros(phi_l.shape)
    S = np.zeros(phi_l.shape)
    for arc in arcs:
        av, bv = ft_visible_arc(arc, phi_e)
        al, bl = ft_visible_arc(arc, phi_l)
        a, b = np.maximum(av, al), np.minimum(bv, bl)
        seen = b > a
        J += np.where(seen, ft_F(b, phi_l, phi_e) - ft_F(a, phi_l, phi_e), 0.0)
        S += np.where(seen, ft_spec_integral(lobe, a, b, d, spec_cos), 0.0)
    for floor in floors:
        av, bv = ft_visible_floor(floor, phi_e)
        al, bl = ft_visible_floor(floor, phi_l)
        length = np.maximum(0.0, np.minimum(bv, bl) - np.maximum(av, al))
        J += np.cos(phi_l) * np.cos(phi_e) * length
        s0 = lobe(zero) * np.cos(phi_e)
        if spec_cos:
            s0 = s0 * np.cos(phi_l)
        S += s0 * length
    den = period * np.cos(phi_e)
    return (J / den).reshape(shape), (S / den).reshape(shape)
