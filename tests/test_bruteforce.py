"""The closed-form visibility of the reference against an independent brute-force sampler.

The sampler knows nothing of occluder sets or interval algebra: it samples points densely on
every circle of one period (and on the floor), keeps those that face L and V and whose rays
along L and V escape every circle of a wide stretch of the periodic profile (solving the
ray–circle quadratic), and sums the integrands with the midpoint rule.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fibertab.models import MODELS
from fibertab.models.hast2006 import Hast2006Params
from fibertab.models.poulin1990 import Poulin1990Params

SQRT3 = math.sqrt(3.0)
N_ARC = 20000
N_FLOOR = 20000
# midpoint-rule error at the interval ends, O(step × integrand)
TOL = 1e-3


def escapes(p: np.ndarray, w: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """Rays p + t·w (t > 0) that miss every unit circle in ``circles`` (p is never inside one)."""
    ok = np.ones(len(p), dtype=bool)
    for c in circles:
        q = p - c
        b = q @ w
        disc = b * b - (np.sum(q * q, axis=1) - 1.0)
        far = -b + np.sqrt(np.maximum(disc, 0.0))
        ok &= ~((disc > 1e-14) & (far > 1e-9))
    return ok


def lobe(kind, n, L, V, normals):
    if kind == "phong":
        R = 2 * (normals @ L)[:, None] * normals - L
        base = R @ V
    else:
        h = (L + V) / np.linalg.norm(L + V)
        base = normals @ h
    return np.where(base > 0, np.maximum(base, 0) ** n, 0.0)


def brute(L, V, centres, tile, period, params, floor=None):
    """(I_d, I_s) by sampling; ``tile`` indexes the circles of one period in ``centres``."""
    u_l = np.array([L[1], L[2]]) / math.hypot(L[1], L[2])
    u_v = np.array([V[1], V[2]]) / math.hypot(V[1], V[2])
    J = S = 0.0
    phi = -np.pi + (np.arange(N_ARC) + 0.5) * (2 * np.pi / N_ARC)
    n2 = np.stack([np.sin(phi), np.cos(phi)], axis=1)  # (B, N) components of n(φ)
    normals = np.stack([np.zeros_like(phi), n2[:, 0], n2[:, 1]], axis=1)
    for k in tile:
        p = centres[k] + n2
        others = np.delete(centres, k, axis=0)
        ok = (n2 @ u_l > 0) & (n2 @ u_v > 0) & (p[:, 1] > 0.0 if floor is not None else True)
        ok &= escapes(p, u_l, others) & escapes(p, u_v, others)
        nl, nv = normals @ L, normals @ V
        J += np.sum(np.where(ok, nl * nv / math.hypot(V[1], V[2]), 0.0)) * (2 * np.pi / N_ARC)
        g = lobe(params.lobe, params.exponent, L, V, normals) * nv / math.hypot(V[1], V[2])
        if params.spec_cos:
            g = g * nl
        S += np.sum(np.where(ok, g, 0.0)) * (2 * np.pi / N_ARC)
    if floor is not None:
        x = (np.arange(N_FLOOR) + 0.5) * (period / N_FLOOR)
        p = np.stack([x, np.zeros_like(x)], axis=1)
        covered = np.zeros_like(x, dtype=bool)
        for c in centres:
            covered |= np.sum((p - c) ** 2, axis=1) < 1.0
        ok = ~covered & escapes(p, u_l, centres) & escapes(p, u_v, centres)
        N = np.array([0.0, 0.0, 1.0])
        g = lobe(params.lobe, params.exponent, L, V, N[None, :])[0] * V[2] / math.hypot(V[1], V[2])
        if params.spec_cos:
            g *= L[2]
        J += np.sum(ok) * L[2] * V[2] / math.hypot(V[1], V[2]) * (period / N_FLOOR)
        S += np.sum(ok) * g * (period / N_FLOOR)
    # normalise by the projected width P cos φ_E (identity 3.2); ρ_V cancels, ρ_L stays in n·L
    cos_pe = V[2] / math.hypot(V[1], V[2])
    return J / (period * cos_pe), S / (period * cos_pe)


def direction(theta, phi):
    return np.array([math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)])


def random_dirs(rng, count):
    return [tuple(rng.uniform(-1.45, 1.45, 4)) for _ in range(count)]


@pytest.mark.parametrize("seed", range(3))
def test_hast2006_visibility_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    params = Hast2006Params(exponent=8.0, lobe=["phong", "blinn", "phong"][seed], spec_cos=seed == 2)
    for tl, pl, tv, pe in random_dirs(rng, 8):
        H = float(rng.choice([0.0, SQRT3, rng.uniform(0, SQRT3)]))
        a = 2 * math.cos(math.asin(H / 2))
        centres = np.array([[k * a, H if k % 2 else 0.0] for k in range(-8, 9)])
        tile = [8, 9]  # low (0, 0) and high (a, H)
        L, V = direction(tl, pl), direction(tv, pe)
        want = brute(L, V, centres, tile, 2 * a, params)
        got = MODELS["hast2006"].evaluate(tl, pl, tv, pe, H, params)
        assert float(got[0]) == pytest.approx(want[0], abs=TOL), (tl, pl, tv, pe, H)
        assert float(got[1]) == pytest.approx(want[1], abs=TOL), (tl, pl, tv, pe, H)


@pytest.mark.parametrize("d, h", [(2.0, 1.0), (4.0, 1.0), (3.0, 0.4), (2.5, -0.5), (8.0, 0.9)])
def test_poulin1990_visibility_matches_brute_force(d, h):
    rng = np.random.default_rng(int(d * 10 + (h + 1) * 100))
    params = Poulin1990Params(exponent=6.0, d=d, h=h)
    centres = np.array([[k * d, h] for k in range(-8, 9)])
    for tl, pl, tv, pe in random_dirs(rng, 6):
        L, V = direction(tl, pl), direction(tv, pe)
        want = brute(L, V, centres, [8], d, params, floor=True)
        got = MODELS["poulin1990"].evaluate(tl, pl, tv, pe, params=params)
        assert float(got[0]) == pytest.approx(want[0], abs=TOL), (tl, pl, tv, pe)
        assert float(got[1]) == pytest.approx(want[1], abs=TOL), (tl, pl, tv, pe)
