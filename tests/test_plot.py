"""Lobe plots (fibertab.figures.lobes): off-screen renders at a fixed window size, judged by what they show.

Every picture test renders the view twice, with and without the part under test (the lobe, the
wireframe), so that the pixels that part covers are known exactly, and compares them with where
the geometry projects through the same camera.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from fibertab.errors import ParameterError
from fibertab.frame import direction

pv = pytest.importorskip("pyvista")
pytest.importorskip("matplotlib")

from fibertab.figures import lobes as plot  # noqa: E402
from fibertab.loaders.table import from_tabulated  # noqa: E402

SIZE = (480, 320)  # every picture here is rendered at this window size


@pytest.fixture(scope="module")
def table5(small_tab):
    """The 5-D hast2006 table of conftest (12^4 angles x 5 heights), in memory."""
    return from_tabulated(small_tab)


@pytest.fixture(scope="module")
def banks_table(runtime):
    from fibertab.tabulate import make_spec, tabulate

    return from_tabulated(tabulate(make_spec("banks1994", theta_l=8, phi_l=8, theta_v=8, phi_e=8), runtime))


def make_view(table, overlay=False, widgets=False, slices=False, **settings):
    source, over = plot.make_sources(table, overlay=overlay)
    return plot.LobeView(source, over, plot.LobeSettings(**settings), resolution=32, overlay_resolution=17,
                         slices=slices, widgets=widgets, off_screen=True, window_size=SIZE)


def render(view):
    img = view.screenshot()
    assert img.shape == (SIZE[1], SIZE[0], 3)
    return img.astype(np.int16)


def covered(view, actor):
    """The pixels ``actor`` covers: where the picture changes when it is hidden."""
    shown = render(view)
    actor.SetVisibility(False)
    hidden = render(view)
    actor.SetVisibility(True)
    return np.abs(shown - hidden).max(axis=-1) > 24, shown, hidden


def project(view, points):
    """Image (column, row) of world points through the view's camera."""
    ren = view.scene
    out = []
    for p in np.atleast_2d(points):
        ren.SetWorldPoint(*p, 1.0)
        ren.WorldToDisplay()
        x, y, _ = ren.GetDisplayPoint()
        out.append((x, SIZE[1] - 1 - y))
    return np.array(out)


def centroid(mask):
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean(), rows.mean()])


def expected_lobe(table, theta_l, phi_l, H, tv, pe, channel="sum"):
    """The lobe's points computed here from Table.eval_angles, with the global scale."""
    out = table.eval_angles(math.radians(theta_l), math.radians(phi_l), tv, pe, H)
    d, s = out[..., 0], out[..., 1]
    data = table.data.astype(np.float64)
    if channel == "sum":
        v, peak = d + s, (data[..., 0] + data[..., 1]).max()
    else:
        k = ("diffuse", "specular").index(channel)
        v, peak = out[..., k], data[..., k].max()
    return v[..., None] / peak * direction(tv, pe)


def grid_points(view):
    return view.lobe.points.reshape(view._grid[0].shape + (3,), order="F")


# --- no heavy imports, settings -----------------------------------------------------------------

def test_importing_the_plot_module_and_the_cli_loads_neither_pyvista_nor_matplotlib():
    code = ("import sys, fibertab, fibertab.figures.lobes, fibertab_cli.main; "
            "heavy = [m for m in ('pyvista', 'matplotlib', 'vtkmodules') if m in sys.modules]; "
            "assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("bad, message", [
    ({"theta_l": 90.0}, "θ_L"), ({"phi_l": -95.0}, "φ_L"), ({"channel": "glossy"}, "diffuse, specular, sum"),
    ({"weights": (-1.0, 1.0)}, "weights"), ({"weights": (0.0, 0.0)}, "not both 0"), ({"H": 2.0}, "√3"),
])
def test_settings_out_of_range_are_refused_with_what_is_allowed(bad, message):
    with pytest.raises(ParameterError, match=message):
        plot.LobeSettings(**bad)


def test_height_follows_the_table(table5, banks_table, runtime):
    from fibertab.tabulate import make_spec, tabulate

    fixed = from_tabulated(tabulate(make_spec("hast2006", theta_l=4, phi_l=4, theta_v=4, phi_e=4, height=0.8),
                                    runtime))
    s = plot.LobeSettings()
    assert plot.resolve_height(s, plot.TableSource(fixed)) == pytest.approx(0.8)
    with pytest.raises(ParameterError, match="holds H = 0.8 only"):
        plot.resolve_height(plot.LobeSettings(H=1.0), plot.TableSource(fixed))
    with pytest.raises(ParameterError, match="no topology height"):
        plot.resolve_height(plot.LobeSettings(H=1.0), plot.TableSource(banks_table))
    assert plot.resolve_height(plot.LobeSettings(H=1.5), plot.TableSource(table5)) == 1.5
    # only a table with an H axis gets the H slider
    for table, sliders in ((table5, {"theta_l", "phi_l", "H"}), (banks_table, {"theta_l", "phi_l"}),
                           (fixed, {"theta_l", "phi_l"})):
        view = make_view(table, widgets=True)
        try:
            assert {k for k in view.widgets if k in ("theta_l", "phi_l", "H")} == sliders
        finally:
            view.close()


def test_a_table_is_overlaid_with_its_own_model_and_parameters(table5):
    main, over = plot.make_sources(table5)
    assert isinstance(main, plot.TableSource) and isinstance(over, plot.ModelSource)
    assert over.model == "hast2006" and over.params == main.params and over.quantity == main.quantity
    _, other = plot.make_sources(table5, model="banks1994", params={"exponent": 5.0})
    assert other.model == "banks1994" and other.params.exponent == 5.0
    _, tuned = plot.make_sources(table5, params={"exponent": 50.0})
    assert tuned.model == "hast2006" and tuned.params.exponent == 50.0
    assert plot.make_sources(table5, overlay=False)[1] is None
    with pytest.raises(ParameterError, match="same quantity"):
        plot.make_sources(table5, quantity="brdf")


# --- the lobe's geometry and the widgets' callbacks ------------------------------------------------

def test_slider_callbacks_move_the_lobe_to_the_table_values(table5):
    from vtkmodules.vtkCommonCore import vtkCommand

    view = make_view(table5, overlay=True, widgets=True, theta_l=30.0, phi_l=0.0, H=0.0)
    try:
        tv, pe = view._grid
        for name, value in (("theta_l", -40.0), ("phi_l", 25.0), ("H", 1.1)):
            widget = view.widgets[name]
            widget.GetRepresentation().SetValue(value)
            widget.InvokeEvent(vtkCommand.InteractionEvent)  # what dragging the slider does
        assert (view.settings.theta_l, view.settings.phi_l, view.H) == (-40.0, 25.0, 1.1)
        np.testing.assert_allclose(grid_points(view), expected_lobe(table5, -40.0, 25.0, 1.1, tv, pe),
                                   rtol=1e-5, atol=1e-6)

        # the channel buttons and the log toggle, clicked
        button = view.widgets["channel specular"]
        button.GetRepresentation().SetState(1)
        button.InvokeEvent(vtkCommand.StateChangedEvent)
        assert view.settings.channel == "specular"
        assert view.widgets["channel sum"].GetRepresentation().GetState() == 0
        np.testing.assert_allclose(grid_points(view),
                                   expected_lobe(table5, -40.0, 25.0, 1.1, tv, pe, channel="specular"),
                                   rtol=1e-5, atol=1e-6)
        radius = np.linalg.norm(grid_points(view), axis=-1)
        toggle = view.widgets["log"]
        toggle.GetRepresentation().SetState(1)
        toggle.InvokeEvent(vtkCommand.StateChangedEvent)
        assert view.settings.log
        # log10(1 + x) / log10(1 + max) ≥ x / max: no point of the lobe moves inwards
        assert np.all(np.linalg.norm(grid_points(view), axis=-1) >= radius - 1e-9)
        assert view.scalar_bar.GetTitle().startswith("log₁₀(1 + x)")

        # the wireframe's checkbox
        toggle = view.widgets["overlay"]
        toggle.GetRepresentation().SetState(0)
        toggle.InvokeEvent(vtkCommand.StateChangedEvent)
        assert not view.overlay_actor.GetVisibility()

        # set from code, the widgets follow
        view.update(theta_l=10.0, H=0.5, channel="diffuse", log=False)
        assert view.widgets["theta_l"].GetRepresentation().GetValue() == pytest.approx(10.0)
        assert view.widgets["H"].GetRepresentation().GetValue() == pytest.approx(0.5)
        assert view.widgets["channel diffuse"].GetRepresentation().GetState() == 1
        assert view.widgets["log"].GetRepresentation().GetState() == 0
    finally:
        view.close()


def test_equivalent_heights_give_the_same_lobe_and_the_fibres_climb(table5):
    """H = 0 and H = √3 are the same flat layer (MODEL.md §5.2); H = 1 is not."""
    view = make_view(table5, channel="diffuse", theta_l=20.0, phi_l=30.0, H=0.0)
    try:
        flat = grid_points(view).copy()
        fibres_flat = view.fibres.bounds
        view.set_height(math.sqrt(3.0))
        np.testing.assert_allclose(grid_points(view), flat, atol=1e-5)
        view.set_height(1.0)
        assert np.max(np.abs(grid_points(view) - flat)) > 0.02
        # the patch: all fibres at one level when flat, the low ones H radii below the high ones at H = 1
        r = plot.FIBRE_RADIUS
        assert fibres_flat[5] - fibres_flat[4] == pytest.approx(2 * r, rel=1e-3)
        assert view.fibres.bounds[5] - view.fibres.bounds[4] == pytest.approx(3 * r, rel=1e-3)
    finally:
        view.close()


def test_a_model_alone_is_its_reference(rng):
    from fibertab import get_model

    view = plot.lobe_view(model="hast2006", params={"exponent": 50.0}, theta_l=25.0, phi_l=-10.0, H=0.7,
                          channel="specular", resolution=12, slices=False, off_screen=True, window_size=SIZE)
    try:
        assert view.overlay is None and isinstance(view.source, plot.ModelSource)
        assert {"theta_l", "phi_l", "H"} <= set(view.widgets)
        tv, pe = view._grid
        _, s = get_model("hast2006").evaluate(math.radians(25.0), math.radians(-10.0), tv, pe, 0.7,
                                              params=view.source.params)
        np.testing.assert_allclose(np.linalg.norm(grid_points(view), axis=-1) * view.scale, s, rtol=1e-9, atol=1e-12)
    finally:
        view.close()


# --- what the pictures hold ------------------------------------------------------------------------

@pytest.mark.parametrize("theta_l", [40.0, -40.0])
def test_the_specular_lobe_is_drawn_where_it_projects_on_the_mirror_side(table5, theta_l):
    view = make_view(table5, channel="specular", theta_l=theta_l, H=0.5)
    view_scale = view.scale
    try:
        mask, _, _ = covered(view, view.lobe_actor)
        assert mask.sum() > 300
        # the picture's lobe is the projected mesh: same extent to a few pixels
        cols, rows = project(view, view.lobe.points[np.linalg.norm(view.lobe.points, axis=1) > 1e-3]).T
        r, c = np.nonzero(mask)
        for got, want in ((c.min(), cols.min()), (c.max(), cols.max()), (r.min(), rows.min()), (r.max(), rows.max())):
            assert abs(got - want) <= 4
        # and it lies on the specular cone's side θ_V = −θ_L, away from the light
        t = math.radians(theta_l)
        mirror = project(view, 0.5 * np.array([-math.sin(t), 0.0, math.cos(t)]))[0]
        light = project(view, 0.5 * np.array([math.sin(t), 0.0, math.cos(t)]))[0]
        at = centroid(mask)
        assert np.linalg.norm(at - mirror) < np.linalg.norm(at - light)
        assert view_scale == pytest.approx(float(table5.data[..., 1].max()), rel=1e-6)
    finally:
        view.close()


def test_changing_the_light_or_the_height_changes_the_picture(table5):
    view = make_view(table5, theta_l=30.0, H=0.0)
    try:
        base = render(view)
        view.set_theta_l(-30.0)
        moved = render(view)
        view.set_theta_l(30.0)
        again = render(view)
        view.set_height(1.0)
        climbed = render(view)
    finally:
        view.close()
    changed = lambda a, b: np.mean(np.abs(a - b).max(axis=-1) > 24)  # noqa: E731
    assert changed(base, again) == 0.0  # the same settings give the same picture
    assert changed(base, moved) > 0.02
    assert changed(base, climbed) > 0.02


def test_the_log_scale_grows_the_lobe_and_changes_the_picture(table5):
    view = make_view(table5, channel="specular", theta_l=35.0, H=0.5)
    try:
        linear, shown, _ = covered(view, view.lobe_actor)
        view.set_log(True)
        log, shown_log, _ = covered(view, view.lobe_actor)
    finally:
        view.close()
    assert log.sum() > 1.2 * linear.sum()
    # every direction's radius grows (log10(1+x) is concave), so the log lobe covers the linear one
    grown = log.copy()
    grown[1:, :] |= log[:-1, :]
    grown[:-1, :] |= log[1:, :]
    grown[:, 1:] |= log[:, :-1]
    grown[:, :-1] |= log[:, 1:]
    assert np.mean(grown[linear]) > 0.97
    assert np.mean(np.abs(shown - shown_log).max(axis=-1) > 24) > 0.01


def test_the_overlay_adds_a_dark_wireframe_over_the_lobe(table5):
    view = make_view(table5, overlay=True, theta_l=30.0, H=0.5)
    try:
        with_wire = render(view)
        view.set_overlay_visible(False)
        without = render(view)
        cols, rows = project(view, view.overlay_mesh.points).T
    finally:
        view.close()
    wire = np.abs(with_wire - without).max(axis=-1) > 24
    assert wire.sum() > 200
    # the wire is drawn black over the lit lobe: its pixels are darker than what they cover
    assert with_wire[wire].mean() < 0.6 * without[wire].mean()
    # and it lies where the model's lobe projects
    r, c = np.nonzero(wire)
    assert cols.min() - 3 <= c.min() and c.max() <= cols.max() + 3
    assert rows.min() - 3 <= r.min() and r.max() <= rows.max() + 3


def test_polar_slices_show_the_lobe_in_the_two_planes(table5):
    fig = plot.polar_slices(table5, theta_l=30.0, phi_l=20.0, H=0.5, channel="diffuse")
    across, along = (ax.get_lines() for ax in fig.axes)
    a = plot.slice_angles()
    zero = np.zeros_like(a)
    want_across = table5.eval_angles(math.radians(30.0), math.radians(20.0), zero - math.radians(30.0), a, 0.5)[..., 0]
    want_along = table5.eval_angles(math.radians(30.0), math.radians(20.0), a, zero, 0.5)[..., 0]
    np.testing.assert_allclose(across[0].get_ydata(), want_across, rtol=1e-9)
    np.testing.assert_allclose(along[0].get_ydata(), want_along, rtol=1e-9)
    assert across[1].get_label() == "model hast2006"  # the overlay, dashed
    # the light's projections: φ_L into the N-B plane, atan(tan θ_L / cos φ_L) into the N-T plane
    light_across = [ln for ln in across if ln.get_label() == "light L"][0].get_xdata()[0]
    light_along = [ln for ln in along if ln.get_label() == "light L"][0].get_xdata()[0]
    assert light_across == pytest.approx(math.radians(20.0))
    assert light_along == pytest.approx(math.atan(math.tan(math.radians(30.0)) / math.cos(math.radians(20.0))))
    mirror = [ln for ln in along if ln.get_label() == "θ_V = −θ_L"][0].get_xdata()[0]
    assert mirror == pytest.approx(math.radians(-30.0))


def test_the_slices_are_drawn_beside_the_lobe_and_follow_the_light(table5):
    view = make_view(table5, slices=True, theta_l=30.0, H=0.5)
    try:
        before = render(view)
        view.set_theta_l(-50.0)
        after = render(view)
        split = int(0.62 * SIZE[0]) + 2
    finally:
        view.close()
    right_b, right_a = before[:, split:], after[:, split:]
    assert np.mean(right_b.max(axis=-1) < 200) > 0.01  # ink: the polar plots
    assert np.mean(np.abs(right_b - right_a).max(axis=-1) > 24) > 0.005


def test_screenshot_writes_the_png(table5, tmp_path):
    out = plot.screenshot(tmp_path / "lobe.png", table5, theta_l=20.0, H=0.3, resolution=16, slices=False,
                          window_size=SIZE)
    import matplotlib.image

    img = matplotlib.image.imread(out)
    assert img.shape[:2] == (SIZE[1], SIZE[0])
    assert img[..., :3].std() > 0.05
    with pytest.raises(ParameterError, match="PNG"):
        plot.screenshot(tmp_path / "lobe.jpg", table5)


def test_an_overlay_model_without_an_overlay_is_refused(table5):
    with pytest.raises(ParameterError, match="without an overlay"):
        plot.make_sources(table5, model="banks1994", overlay=False)


@pytest.mark.parametrize("scale", ["lobe", 0.5])
def test_the_lobe_scale_is_its_own_maximum_or_a_given_number(scale):
    view = plot.lobe_view(model="banks1994", channel="specular", theta_l=30.0, scale=scale, resolution=12,
                          slices=False, widgets=False, off_screen=True, window_size=SIZE)
    try:
        radius = np.linalg.norm(view.lobe.points, axis=1)
        values = view.lobe.point_data["value"]
        if scale == "lobe":
            assert radius.max() == pytest.approx(1.0)
            view.set_theta_l(60.0)  # another light: its lobe fills the view again
            assert np.linalg.norm(view.lobe.points, axis=1).max() == pytest.approx(1.0)
        else:
            np.testing.assert_allclose(radius * scale, values, rtol=1e-12, atol=1e-15)
            assert view.lobe_actor.mapper.scalar_range == pytest.approx((0.0, scale))
    finally:
        view.close()


def test_the_high_fibres_of_the_patch_climb_with_H_and_the_low_ones_stay(table5):
    view = make_view(table5, channel="diffuse", H=0.0)
    r = plot.FIBRE_RADIUS
    try:
        low0, high0 = view.fibres.bounds[4:6]
        for H in (0.6, 1.2, 1.7):
            view.set_height(H)
            low, high = view.fibres.bounds[4:6]
            assert low == pytest.approx(low0, abs=1e-6)  # the low fibres rest where they were
            assert high == pytest.approx(high0 + r * H, rel=1e-3)  # the high ones have climbed by H radii
            assert high <= 1e-9  # below the lobe's origin
    finally:
        view.close()


def test_screenshots_have_no_sliders_or_buttons(table5, tmp_path):
    import matplotlib.image

    out = plot.screenshot(tmp_path / "lobe.png", table5, theta_l=20.0, H=0.3, resolution=32, slices=False,
                          overlay=False, window_size=SIZE)
    png = np.round(matplotlib.image.imread(out)[..., :3] * 255).astype(np.int16)
    bare = make_view(table5, theta_l=20.0, H=0.3)
    with_widgets = make_view(table5, widgets=True, theta_l=20.0, H=0.3)
    try:
        a, b = render(bare), render(with_widgets)
    finally:
        bare.close()
        with_widgets.close()
    assert np.mean(np.abs(b - a).max(axis=-1) > 24) > 0.005  # the widgets are visible in a window ...
    assert np.mean(np.abs(png - a).max(axis=-1) > 24) < 0.002  # ... and absent from the screenshot


def _ink_rows(img, cols, rows):
    """Rows (in ``rows``) holding dark text within the columns ``cols``."""
    region = img[rows[0]:rows[1], cols[0]:cols[1]]
    return np.nonzero((region.max(axis=-1) < 140).any(axis=1))[0] + rows[0]


def test_the_colour_bar_title_keeps_clear_of_the_top_label(table5):
    view = plot.LobeView(*plot.make_sources(table5, overlay=False),
                         plot.LobeSettings(channel="specular", log=True, H=1.2), resolution=16,
                         slices=False, widgets=False, off_screen=True, window_size=(960, 540))
    try:
        img = view.screenshot().astype(np.int16)
    finally:
        view.close()
    top_colour = np.array([253, 231, 37])  # viridis' top: the bar's upper end
    ys, xs = np.nonzero(np.abs(img - top_colour).max(axis=-1) < 40)
    y_top, x0, x1 = ys.min(), xs.min(), xs.max()
    ink = _ink_rows(img, (x0 - 60, x1 + 80), (y_top - 70, y_top))
    assert ink.size, "no title or label above the bar"
    # from the bar's top upwards: the top label's upper half, then a clear gap, then the title
    gaps = np.diff(ink[::-1] * -1)
    assert gaps.max() >= 4, ink


def test_the_readme_log_specular_example_shows_a_lobe(table5):
    """`plot FILE -H 1.2 -c specular --log --scale lobe`: the lobe fills a good part of the view,
    and the slice across the fibres (on the specular cone) is not empty."""
    source, _ = plot.make_sources(table5, overlay=False)
    settings = plot.LobeSettings(channel="specular", log=True, H=1.2)
    areas = {}
    for scale in ("global", "lobe"):
        view = plot.LobeView(source, None, settings, resolution=24, slices=False, widgets=False, off_screen=True,
                             window_size=SIZE, scale=scale)
        try:
            areas[scale] = covered(view, view.lobe_actor)[0].mean()
        finally:
            view.close()
    assert areas["lobe"] > 0.015 and areas["lobe"] > 4 * areas["global"], areas
    fig = plot.polar_slices(table5, overlay=False, theta_l=30.0, H=1.2, channel="specular", log=True)
    across, along = (ax.get_lines()[0].get_ydata() for ax in fig.axes)
    assert across.max() > 0.5 * along.max()
