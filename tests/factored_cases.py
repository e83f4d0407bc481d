"""One bad file per refusal of a factored table (docs/FORMAT.md §13.6, rows F1–F28), for the Python
loader's tests and any other loader's (the C++ header's, like tests/format_cases.py for dense files).

``FCASES[id](src, folder)`` writes a file that breaks exactly the rule of row ``id`` and returns its
path: a loader must refuse it with that row's message. ``src`` is a sound factored 5-D table file.
"""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path
from typing import Any, Callable

import numpy as np

from format_cases import FORMAT_MD, Refusal


def factored_refusals() -> dict[str, Refusal]:
    """The rows of FORMAT.md §13.6, by id (every factored refusal is a CorruptFileError)."""
    rows = {}
    for line in FORMAT_MD.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^\| (F\d+) \| .+? \| `([^`]+)` \|$", line)
        if m:
            rows[m.group(1)] = Refusal(m.group(1), "CorruptFileError", m.group(2))
    return rows


def _read(src: Path) -> tuple[dict[str, Any], dict[str, Any], np.ndarray]:
    import OpenEXR

    f = OpenEXR.File(str(src), separate_channels=True)
    header = dict(f.header())
    image = np.asarray(f.channels()["factors"].pixels)
    return header, json.loads(header["fibertab"]), image


def write(path: Path, doc: Any, image: np.ndarray, channel: str = "factors") -> Path:
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "fibertab": json.dumps(doc, ensure_ascii=False)}
    OpenEXR.File(header, {channel: image}).write(str(path))
    return path


def edit(change: Callable[[dict[str, Any]], Any]) -> Callable[[Path, Path], Path]:
    def build(src: Path, folder: Path) -> Path:
        _, doc, image = _read(src)
        doc = copy.deepcopy(doc)
        change(doc)
        return write(folder / "case.exr", doc, image)
    return build


def _set(*where: Any, value: Any) -> Callable[[dict[str, Any]], None]:
    def change(doc: dict[str, Any]) -> None:
        obj = doc
        for k in where[:-1]:
            obj = obj[k]
        obj[where[-1]] = value
    return change


def _drop(key: str) -> Callable[[dict[str, Any]], None]:
    return lambda doc: doc.pop(key)


def _huge(doc: dict[str, Any]) -> None:
    n = 65536
    s = [-0.5 * math.pi * math.cos((2 * i + 1) * math.pi / (2 * n)) for i in range(n)]
    for k in (0, 1):
        doc["axes"][k].update(samples=s, count=n)


def _swap_axes(doc: dict[str, Any]) -> None:
    doc["axes"][0], doc["axes"][1] = doc["axes"][1], doc["axes"][0]
    doc["axes"][0]["name"], doc["axes"][1]["name"] = "phi_l", "phi_e"
    doc["axes"][2], doc["axes"][3] = doc["axes"][3], doc["axes"][2]


def _bend(doc: dict[str, Any]) -> None:
    doc["axes"][0]["samples"][2] += 1e-4


def _other_channel(src: Path, folder: Path) -> Path:
    _, doc, image = _read(src)
    return write(folder / "case.exr", doc, image, channel="diffuse")


FCASES: dict[str, Callable[[Path, Path], Path]] = {
    "F1": edit(_set("kind", value="sparse")),
    "F2": edit(_drop("factors")),
    "F3": edit(_set("model", value={"name": "hast2006"})),
    "F4": edit(_set("quantity", value="radiance")),
    "F5": edit(_set("pixel_type", value="float64")),
    "F6": edit(lambda d: d.update(axes=d["axes"][:2])),
    "F7": edit(lambda d: d["axes"][0].pop("samples")),
    "F8": edit(_set("axes", 0, "name", value="theta_l")),
    "F9": edit(lambda d: d["axes"][0].update(samples=[0.1], count=1)),
    "F10": edit(_set("axes", 0, "count", value=3)),
    "F11": edit(_set("axes", 0, "folded", value=True)),
    "F12": edit(_set("axes", 0, "sampling", value="log")),
    "F13": edit(_set("axes", 0, "domain", value=[0.0])),
    "F14": edit(lambda d: d["axes"][0]["samples"].reverse()),
    "F15": edit(lambda d: d["axes"][3].update(samples=[-0.1] + d["axes"][3]["samples"][1:])),
    "F16": edit(lambda d: d["axes"][2].update(samples=[2.0 * x for x in d["axes"][2]["samples"]])),
    "F17": edit(lambda d: d["axes"][0].update(samples=[2.0 * x for x in d["axes"][0]["samples"]])),
    "F18": edit(_bend),
    "F19": edit(_swap_axes),
    "F20": edit(_huge),
    "F21": edit(_set("fixed", value=[])),
    "F22": edit(_set("fixed", value={"H": 0.5})),
    "F23": edit(_set("factors", "specular", "kappa", value=-1.0)),
    "F24": edit(_set("layout", "width", value="wide")),
    "F25": edit(_set("layout", "rows", value=["phi_l", "H"])),
    "F26": edit(_set("layout", "planes", value=3)),
    "F27": edit(_set("channels", value=[{"name": "diffuse"}])),
    "F28": _other_channel,
}
