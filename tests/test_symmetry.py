"""Physical properties of exported tables (MODEL.md §8): mirror symmetries, reciprocity where
the model has it, the θ-independence of the diffuse, and H = 0 ≡ H = √3."""

from __future__ import annotations

import numpy as np
import pytest

from fibertab.loaders.table import from_tabulated
from fibertab.tabulate import make_spec, tabulate

# float32 kernels take mirrored inputs through other branches of the same formulas
TOL = 2e-5
N = 10  # samples per angle axis (symmetric about 0: cell centres)


def table(model, runtime, quantity="intensity", params=None, heights=5, fold=False, mirror=False):
    """A small table; by default every cell computed by the kernel (no mirroring), so that the
    symmetries tested below are the kernels' and the model's, not the exporter's."""
    spec = make_spec(model, params, theta_l=N, phi_l=N, theta_v=N, phi_e=N, heights=heights,
                     quantity=quantity, fold=fold)
    return from_tabulated(tabulate(spec, runtime, mirror=mirror))


MODELS = ["banks1994", "poulin1990", "hast2006"]


@pytest.mark.parametrize("model", MODELS)
def test_finite_nonnegative_bounded(model, runtime):
    t = table(model, runtime)
    assert np.isfinite(t.data).all() and (t.data >= 0).all()
    assert t.data.max() <= 1.0 + 1e-6  # intensities lie in [0, 1]


@pytest.mark.parametrize("model", MODELS)
def test_mirror_B(model, runtime):
    """f(θ_L, φ_L, θ_V, φ_E) = f(θ_L, −φ_L, θ_V, −φ_E)."""
    d = table(model, runtime).data
    np.testing.assert_allclose(d, d[:, ::-1, :, ::-1], rtol=0, atol=TOL)


@pytest.mark.parametrize("model", MODELS)
def test_reverse_T(model, runtime):
    """f(θ_L, φ_L, θ_V, φ_E) = f(−θ_L, φ_L, −θ_V, φ_E)."""
    d = table(model, runtime).data
    np.testing.assert_allclose(d, d[::-1, :, ::-1], rtol=0, atol=TOL)


def test_height_zero_equals_sqrt3(runtime):
    d = table("hast2006", runtime, heights=7).data
    np.testing.assert_allclose(d[..., 0, :], d[..., -1, :], rtol=0, atol=TOL)
    assert np.abs(d[..., 0, :] - d[..., 3, :]).max() > 0.05  # but the topology in between differs


def _swap(d):
    """f(L, V) -> f(V, L): exchange (θ_L, φ_L) with (θ_V, φ_E)."""
    return d.transpose(2, 3, 0, 1, *range(4, d.ndim))


@pytest.mark.parametrize("model", ["poulin1990", "hast2006"])
def test_diffuse_brdf_is_reciprocal(model, runtime):
    t = table(model, runtime, quantity="brdf")
    D = t.channel("diffuse")
    scale = np.abs(D).max()
    np.testing.assert_allclose(D, _swap(D), rtol=0, atol=TOL * scale)


def test_specular_reciprocal_only_with_spec_cos(runtime):
    S_cos = table("hast2006", runtime, quantity="brdf", params={"spec_cos": True}).channel("specular")
    np.testing.assert_allclose(S_cos, _swap(S_cos), rtol=0, atol=TOL * np.abs(S_cos).max())
    S = table("hast2006", runtime, quantity="brdf").channel("specular")
    assert np.abs(S - _swap(S)).max() > 1e-3 * np.abs(S).max()  # §8.3: the default is not


@pytest.mark.parametrize("model", ["poulin1990", "hast2006"])
def test_diffuse_separates(model, runtime):
    """§8.2: I_d / cos θ_L depends on (φ_L, φ_E, H) only."""
    t = table(model, runtime)
    cos_tl = np.cos(t.axis("theta_l").samples)
    D = t.channel("diffuse") / cos_tl.reshape((-1,) + (1,) * (t.data.ndim - 2))
    ref = D[N // 2, :, N // 2][:, None]  # one (θ_L, θ_V) slice, broadcast over θ_V
    for i in range(N):
        np.testing.assert_allclose(D[i], np.broadcast_to(ref, D[i].shape), rtol=0, atol=TOL / cos_tl.min())


@pytest.mark.parametrize("model", MODELS)
def test_folded_table_unfolds_to_the_full_table(model, runtime):
    full = table(model, runtime)
    folded = table(model, runtime, fold=True)
    assert folded.axis("theta_l").samples.size == N  # unfolded by the loader
    np.testing.assert_array_equal(folded.axis("phi_l").samples, full.axis("phi_l").samples)
    np.testing.assert_allclose(folded.data, full.data, rtol=0, atol=TOL)
    # the stored half is computed, not mirrored: bit-identical to the full table there
    np.testing.assert_array_equal(folded.data[N // 2:, N // 2:], full.data[N // 2:, N // 2:])


@pytest.mark.parametrize("model", MODELS)
def test_mirrored_export_equals_direct_tabulation(model, runtime):
    """The exporter computes θ_L > 0, φ_L > 0 and mirrors the rest: same table, exactly symmetric."""
    direct = table(model, runtime).data
    mirrored = table(model, runtime, mirror=True).data
    np.testing.assert_allclose(mirrored, direct, rtol=0, atol=TOL)
    np.testing.assert_array_equal(mirrored, mirrored[:, ::-1, :, ::-1])
    np.testing.assert_array_equal(mirrored, mirrored[::-1, :, ::-1])


def test_odd_resolutions_are_computed_in_full(runtime):
    from fibertab.tabulate import can_mirror

    spec = make_spec("hast2006", theta_l=7, phi_l=8, theta_v=6, phi_e=6, heights=2)
    assert not can_mirror(spec)
    assert can_mirror(make_spec("hast2006", theta_l=8, phi_l=8, theta_v=5, phi_e=7, heights=2))
    t = from_tabulated(tabulate(spec, runtime))
    np.testing.assert_allclose(t.data, t.data[::-1, :, ::-1], rtol=0, atol=TOL)


@pytest.mark.parametrize("mirror", [True, False])
def test_chunk_size_does_not_change_the_table(runtime, mirror):
    spec = make_spec("hast2006", theta_l=6, phi_l=8, theta_v=5, phi_e=7, heights=3)
    whole = tabulate(spec, runtime, mirror=mirror)
    done = []
    pieces = tabulate(spec, runtime, mirror=mirror, chunk=37, progress=done.append)
    for c in whole.channels:
        np.testing.assert_array_equal(whole.channels[c], pieces.channels[c])
    assert sum(done) == spec.cells and len(done) > 1  # progress counts every table cell once
