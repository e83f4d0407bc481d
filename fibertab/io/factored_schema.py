"""The JSON document of a factored table (docs/FORMAT.md §13): what fibertab writes and checks.

A factored table stores, for a Phong model, the θ-free factors D(φ_L, φ_E[, H]) and
Ĝ(φ_L, φ_E[, H], r) = G·√(1 + κ r) as planes of one EXR channel ``factors``; the document says
how a lookup rebuilds (I_d, I_s) from them (``factors``) and how each axis maps to its sample
index in closed form (``sampling``, docs/FORMAT.md §13.3).
"""

from __future__ import annotations

import math
import platform
from typing import Any

import numpy as np

from fibertab.axes import HEIGHT_AXIS, R_AXIS, WARPS, Axis, evenly_warped
from fibertab.io.schema import (FACTORED_FORMAT_VERSION, check_head, model_json, FORMAT_NAME, FRAME, KIND_CHECKS, MAX_AXIS_SAMPLES, MAX_CELLS,
                                MIN_AXIS_SAMPLES, QUANTITY_DEFINITIONS, _integer, _need,
                                _number, _shown, created)
from fibertab.models.base import SQRT3

#: the keys every factored document has (docs/FORMAT.md §13.2)
FACTORED_REQUIRED_KEYS = ("model", "quantity", "pixel_type", "axes", "factors", "layout", "channels")
#: the one channel of a factored table
FACTORS_CHANNEL = "factors"
FACTORED_AXES = ("phi_l", "phi_e", HEIGHT_AXIS, R_AXIS)
#: storage order of the values (the last fastest): image rows (H, φ_L), columns (plane, φ_E)
FACTORED_STORAGE_ORDER = (HEIGHT_AXIS, "phi_l", "plane", "phi_e")
FACTORED_ROWS = (HEIGHT_AXIS, "phi_l")
FACTORED_COLUMNS = ("plane", "phi_e")

RECONSTRUCTION = (
    "rho_L = cos(theta_l), rho_V = cos(theta_v), c = cos(theta_l + theta_v); "
    "I_d = rho_L^a * D(phi_l, phi_e[, H]); "
    "I_s = c^n * rho_L^b * Ghat(phi_l, phi_e[, H], r) / sqrt(1 + kappa * r) with r = 2 rho_L rho_V / c if c > 0, "
    "else I_s = 0; a brdf table divides both by cos(theta_l') cos(phi_l'), theta_l' clamped to "
    "|theta_l'| <= pi/2 - 0.001 and phi_l' to the phi_l axis' outermost samples; every factor is "
    "interpolated multilinearly in the axes' sample indices u (docs/FORMAT.md §13)")


def build_factored(spec: Any, device: str, generator_version: str) -> dict[str, Any]:
    """The JSON document of a tabulated :class:`~fibertab.tabulate.factored.FactoredSpec`."""
    model = spec.model_obj
    a, b = spec.powers
    height, width = spec.image_shape
    rows = [n for n in FACTORED_ROWS if n != HEIGHT_AXIS or spec.has_height_axis]
    order = [n for n in FACTORED_STORAGE_ORDER if n != HEIGHT_AXIS or spec.has_height_axis]
    n_r = spec.axis(R_AXIS).count
    return {
        "format": FORMAT_NAME,
        "format_version": FACTORED_FORMAT_VERSION,
        "kind": "factored",
        "model": model_json(model, spec),
        "fixed": ({HEIGHT_AXIS: spec.fixed_height} if spec.fixed_height is not None else {}),
        "quantity": spec.quantity,
        "quantity_definition": QUANTITY_DEFINITIONS[spec.quantity],
        "frame": FRAME,
        "pixel_type": "float32" if spec.precision == "float" else "float16",
        "axes": [_axis_json(ax) for ax in spec.axes],
        "factors": {
            "diffuse": {"cos_theta_l_power": float(a)},
            "specular": {"exponent": float(spec.exponent), "cos_theta_l_power": float(b),
                         "kappa": float(spec.kappa)},
            "reconstruction": RECONSTRUCTION,
        },
        "layout": {
            "storage_order": order,
            "rows": rows,
            "columns": list(FACTORED_COLUMNS),
            "planes": 1 + n_r,
            "width": width,
            "height": height,
            "description": ("The values in storage_order with the last axis fastest, read row by row: pixel "
                            "(x, y) has y = i_H * n_phi_l + i_phi_l and x = plane * n_phi_e + i_phi_e. Plane 0 "
                            "holds D, plane 1 + j holds Ghat at the r axis' sample j; each tile of n_phi_e x "
                            "n_phi_l pixels is one plane at one height."),
        },
        "channels": [{"name": FACTORS_CHANNEL,
                      "definition": "plane 0: D; plane 1 + j: Ghat(r_j) = G(r_j) sqrt(1 + kappa r_j)"}],
        "interpolation": ("multilinear in each axis' sample index u, which its sampling gives in closed form "
                          "(docs/FORMAT.md §13.3); clamped to the outermost samples"),
        "generator": {
            "name": "fibertab",
            "version": generator_version,
            "device": device,
            "python": platform.python_version(),
            "created": created().isoformat(timespec="seconds"),
        },
    }


def _axis_json(ax: Axis) -> dict[str, Any]:
    obj = ax.to_json()
    obj["folded"] = False
    obj["index_map"] = WARPS[ax.sampling]
    return obj


def _check_axis(obj: Any, where: str) -> Axis:
    _need(isinstance(obj, dict) and "name" in obj and "samples" in obj, where, "an axis lacks its name or samples")
    name = obj["name"]
    _need(isinstance(name, str) and name in FACTORED_AXES, where, f"unknown axis {_shown(name)}")
    samples = obj["samples"]
    _need(isinstance(samples, list) and MIN_AXIS_SAMPLES <= len(samples) <= MAX_AXIS_SAMPLES
          and all(_number(v) for v in samples), where,
          f"axis {name}: 'samples' must list {MIN_AXIS_SAMPLES} to {MAX_AXIS_SAMPLES} numbers")
    _need(_integer(obj.get("count")) and obj["count"] == len(samples), where,
          f"axis {name}: count does not match its samples")
    _need(obj.get("folded", False) is False, where, f"axis {name}: a factored table folds no axis")
    sampling = obj.get("sampling")
    _need(isinstance(sampling, str) and sampling in WARPS, where,
          f"axis {name}: a factored table's sampling must be one of {', '.join(WARPS)}; got {_shown(sampling)}")
    domain = obj.get("domain")
    _need(isinstance(domain, list) and len(domain) == 2 and all(_number(v) for v in domain), where,
          f"axis {name}: 'domain' must be two numbers")
    ax = Axis.from_json(obj)
    _need(bool((ax.samples[1:] > ax.samples[:-1]).all()), where, f"axis {name}: samples must increase")
    if name == R_AXIS:
        _need(ax.samples[0] >= 0.0, where, "axis r: samples must be ≥ 0")
    elif name == HEIGHT_AXIS:
        _need(ax.samples[0] >= 0.0 and ax.samples[-1] <= SQRT3 + 1e-12, where, "axis H: samples must lie in [0, √3]")
    else:
        _need(bool(np.all(np.abs(ax.samples) < 0.5 * math.pi)), where, f"axis {name}: samples must lie in (−π/2, π/2)")
    _need(evenly_warped(ax), where, f"axis {name}: its samples are not equally spaced in its sampling's index map "
          f"{WARPS[sampling]}")
    return ax


def _factor_number(v: Any, least: float = 0.0) -> bool:
    return _number(v) and math.isfinite(v) and v >= least


def check_factored(doc: dict[str, Any], where: str) -> dict[str, Any]:
    """Validate a factored document key by key (docs/FORMAT.md §13.6); ``format``,
    ``format_version`` and ``kind`` are already checked. Returns the document with the parsed axes
    under ``_axes``."""
    check_head(doc, where, FACTORED_REQUIRED_KEYS)
    axes = doc["axes"]
    _need(isinstance(axes, list) and 3 <= len(axes) <= 4, where, "a factored table's 'axes' must list 3 or 4 axes")
    parsed = [_check_axis(obj, where) for obj in axes]
    names = [a.name for a in parsed]
    _need(names in (["phi_l", "phi_e", R_AXIS], ["phi_l", "phi_e", HEIGHT_AXIS, R_AXIS]), where,
          f"a factored table's axes must be phi_l, phi_e [, H], r in that order; got {', '.join(names)}")
    by_name = {a.name: a.count for a in parsed}
    n_h = by_name.get(HEIGHT_AXIS, 1)
    planes = 1 + by_name[R_AXIS]
    cells = n_h * by_name["phi_l"] * by_name["phi_e"] * planes
    _need(cells <= MAX_CELLS, where, f"the axes describe {cells} values, more than the {MAX_CELLS} allowed")
    fixed = doc.get("fixed", {})
    _need(isinstance(fixed, dict), where, "'fixed' must be an object")
    if HEIGHT_AXIS in fixed:
        h = fixed[HEIGHT_AXIS]
        _need(HEIGHT_AXIS not in names and _number(h) and 0.0 <= h <= SQRT3, where,
              "fixed H must be a number in [0, √3], in a table without an H axis")
    fac = doc["factors"]
    ok = (isinstance(fac, dict) and isinstance(fac.get("diffuse"), dict) and isinstance(fac.get("specular"), dict)
          and _factor_number(fac["diffuse"].get("cos_theta_l_power"))
          and _factor_number(fac["specular"].get("cos_theta_l_power"))
          and _factor_number(fac["specular"].get("exponent"))
          and _factor_number(fac["specular"].get("kappa")))
    _need(ok, where, "'factors' must give diffuse.cos_theta_l_power and specular.exponent, "
          "specular.cos_theta_l_power and specular.kappa as numbers ≥ 0")
    lay = doc["layout"]
    _need(isinstance(lay, dict) and _integer(lay.get("width")) and _integer(lay.get("height")),
          where, "the layout lacks its width and height")
    order = [n for n in FACTORED_STORAGE_ORDER if n != HEIGHT_AXIS or HEIGHT_AXIS in by_name]
    rows = [n for n in FACTORED_ROWS if n != HEIGHT_AXIS or HEIGHT_AXIS in by_name]
    _need(lay.get("storage_order") == order and lay.get("rows") == rows
          and lay.get("columns") == list(FACTORED_COLUMNS), where,
          f"the layout must have storage_order {', '.join(order)}, rows {', '.join(rows)} and columns "
          f"{', '.join(FACTORED_COLUMNS)}")
    _need(lay.get("planes") == planes and lay["width"] == planes * by_name["phi_e"]
          and lay["height"] == n_h * by_name["phi_l"], where,
          "the layout's planes, width x height do not match the axes' sample counts")
    chans = doc["channels"]
    _need(isinstance(chans, list) and [c.get("name") if isinstance(c, dict) else None for c in chans]
          == [FACTORS_CHANNEL], where, f"a factored table's channels must be '{FACTORS_CHANNEL}'")
    doc["_axes"] = parsed
    doc.setdefault("kind", "factored")
    return doc


KIND_CHECKS["factored"] = check_factored


def factored_cells(axes: list[Axis]) -> int:
    """The values a factored table holds (every plane of every (φ_L, φ_E, H))."""
    n = {a.name: a.count for a in axes}
    return n.get(HEIGHT_AXIS, 1) * n["phi_l"] * n["phi_e"] * (1 + n[R_AXIS])

