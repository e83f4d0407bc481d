"""The README's images come from the commands printed under them (docs/make_images.py).

The script runs the README's own commands (at small sizes here) and the pictures are judged by
their pixels; the committed images are checked against what those commands make (their size,
and the figure's difference rows), so that a change of a command or of the figure shows.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyvista")
Image = pytest.importorskip("PIL.Image")

from fibertab.figures import figure as fig  # noqa: E402
from fibertab.figures import render as rd  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("make_images", ROOT / "docs" / "make_images.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_images", mod)  # dataclasses look their module up there
    spec.loader.exec_module(sys.modules["make_images"])
    mod = sys.modules["make_images"]
    return mod


def test_every_readme_image_has_the_command_that_writes_it():
    mi = _script()
    setup, images = mi.readme_images((ROOT / "README.md").read_text(encoding="utf-8"))
    assert setup == [["export", "-o", "silk.exr"]]  # the quick start's table, which the later commands read
    names = sorted(Path(i.path).name for i in images)
    assert names == sorted(p.name for p in (ROOT / "docs" / "images").glob("*.png"))
    for image in images:
        assert any(image.path in cmd for cmd in image.commands)


@pytest.fixture(scope="module")
def small_images(tmp_path_factory):
    out = tmp_path_factory.mktemp("images")
    written = _script().make(out, small=True)
    return {p.name: np.asarray(Image.open(p).convert("RGB")).astype(np.int16) for p in written}


def _difference_rows_are_coloured(img, panel, rows=4):
    w, h = panel
    for k in range(len(fig.DIFFERENCES)):
        for j in range(2):
            x, y = fig.panel_origin(rows + k, j, panel)
            tile = img[y:y + h, x:x + w]
            red = (tile[..., 0] - tile[..., 2] > 40).mean()
            blue = (tile[..., 2] - tile[..., 0] > 40).mean()
            assert red + blue > 0.005, (k, j)
            assert (np.abs(tile - fig.DIFFERENCE_BACKGROUND).max(axis=-1) == 0).mean() > 0.1  # off the torus


def test_the_small_torus_figure_has_its_rows_below_white_and_its_difference_rows(small_images):
    img = small_images["torus.png"]
    panel = (96, 80)
    assert img.shape[1::-1] == fig.figure_size(panel, 4, 2)
    for i in range(4):
        for j in range(2):
            x, y = fig.panel_origin(i, j, panel)
            tile = img[y:y + 80, x:x + 96]
            assert 120 < tile.max() < 255
    _difference_rows_are_coloured(img, panel)


def test_the_small_lobe_picture_shows_the_lobe_and_the_slices(small_images):
    img = small_images["lobe.png"]
    assert img.shape == (300, 480, 3)
    left, right = img[:, : int(0.62 * 480)], img[:, int(0.62 * 480) + 2:]
    viridis = (left[..., 1] > left[..., 0] + 30) & (left[..., 2] > left[..., 0])  # the lobe's blues and greens
    assert viridis.mean() > 0.005
    assert (right.max(axis=-1) < 200).mean() > 0.01  # the polar slices' ink


def test_the_committed_images_are_what_the_readme_commands_make():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    lobe = Image.open(ROOT / "docs" / "images" / "lobe.png")
    size = re.search(r"--window-size (\d+)x(\d+) -o docs/images/lobe.png", readme)
    assert size and lobe.size == (int(size.group(1)), int(size.group(2)))
    torus = np.asarray(Image.open(ROOT / "docs" / "images" / "torus.png").convert("RGB")).astype(np.int16)
    panel = (rd.Settings().width, rd.Settings().height)
    assert torus.shape[1::-1] == fig.figure_size(panel, 4, 2)
    _difference_rows_are_coloured(torus, panel)


def _lod_panels(img, w, gap=4):
    bg = img[0, -1]
    return [np.abs(img[:, i * (w + gap):i * (w + gap) + w] - bg).max(axis=-1) > 12 for i in range(3)]


def test_the_small_lod_picture_shows_the_torus_at_three_distances(small_images):
    img = small_images["lod.png"]
    assert img.shape == (120, 3 * 160 + 2 * 4, 3)
    near, mid, far = (p.mean() for p in _lod_panels(img, 160))
    assert near > mid > far > 0.005  # farther, smaller


def test_the_committed_lod_picture_is_what_the_readme_command_makes():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    size = re.search(r"--size (\d+)x(\d+)((?: --distance [\d.]+)+) -f", readme)
    assert size, "the README's fibertab view command"
    w, h, n = int(size.group(1)), int(size.group(2)), size.group(3).count("--distance")
    img = np.asarray(Image.open(ROOT / "docs" / "images" / "lod.png").convert("RGB")).astype(np.int16)
    assert img.shape == (h, n * w + (n - 1) * 4, 3)
    near, mid, far = (p.mean() for p in _lod_panels(img, w))
    assert near > mid > far > 0.005
