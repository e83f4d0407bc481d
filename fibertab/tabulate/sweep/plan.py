"""A sweep's plan: TOML or ``NAME=V1,V2`` items, expanded into rows, each row a table spec and its file name."""

from __future__ import annotations

import itertools
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from fibertab.errors import FibertabError, PlanError, SweepError
from fibertab.tabulate import settings as _settings


#: the `fibertab export` settings a plan may give (fibertab.tabulate.settings); every other key
#: is a model parameter
SETTINGS = _settings.SETTINGS


# ---------------------------------------------------------------- the plan


def _all_parameters() -> set[str]:
    from fibertab.models import MODELS

    return {n for m in MODELS.values() for n in m.params_type.names()}


def _check_keys(keys: Iterable[str], where: str) -> None:
    allowed = set(SETTINGS) | _all_parameters()
    unknown = sorted(set(keys) - allowed - set(_settings.OLD_KEYS))
    if unknown:
        raise PlanError(f"{where}: unknown key {', '.join(map(repr, unknown))}; a plan takes the settings "
                        f"{', '.join(SETTINGS)} and the model parameters {', '.join(sorted(_all_parameters()))}")


def parse_value(raw: str) -> Any:
    """A command-line value as TOML would type it: integer, float, true/false, else the text."""
    text = raw.strip()
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_item(item: str) -> tuple[str, list[Any]]:
    """``NAME=V1,V2,...`` or ``NAME=START:STOP:COUNT`` (COUNT equal steps, both ends included)."""
    if "=" not in item:
        raise PlanError(f"-p takes NAME=V1,V2,... or NAME=START:STOP:COUNT; got {item!r}")
    name, raw = (s.strip() for s in item.split("=", 1))
    _check_keys([name], f"-p {item}")
    parts = raw.split(":")
    if len(parts) == 3 and all(isinstance(parse_value(p), (int, float)) and not isinstance(parse_value(p), bool)
                               for p in parts):
        start, stop, count = (parse_value(p) for p in parts)
        if not isinstance(count, int) or count < 1:
            raise PlanError(f"-p {item}: COUNT must be a whole number ≥ 1; got {parts[2]!r}")
        values = [float(v) for v in np.linspace(float(start), float(stop), count)]
        return name, values
    values = [parse_value(v) for v in raw.split(",") if v.strip()]
    if not values:
        raise PlanError(f"-p {item}: no values")
    return name, values


def _toml_loads(text: str, where: str) -> dict[str, Any]:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PlanError(f"{where} is not valid TOML: {exc}") from None


def read_plan(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The TOML document of a plan file."""
    path = Path(path)
    # what the file system holds is a SweepError (the command line's exit 1); what the plan says, a PlanError (2)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SweepError(f"the plan '{path}' does not exist") from None
    except IsADirectoryError:
        raise SweepError(f"the plan '{path}' is a folder, not a TOML file") from None
    except OSError as exc:
        raise SweepError(f"cannot read the plan '{path}': {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise PlanError(f"the plan '{path}' is not UTF-8 text: {exc}") from None
    return _toml_loads(text, f"the plan '{path}'")


def expand(doc: Mapping[str, Any], items: Sequence[str] = (), where: str = "the plan") -> list[dict[str, Any]]:
    """The rows (one mapping of settings and parameters per table) of a plan document, with
    ``-p`` ``items`` added to its product (an item replaces the plan's list or value of that name)."""
    doc = dict(doc)
    product = doc.pop("product", {})
    tables = doc.pop("tables", None)
    if not isinstance(product, dict):
        raise PlanError(f"{where}: [product] must be a table of value lists")
    if tables is not None and not (isinstance(tables, list) and all(isinstance(t, dict) for t in tables)):
        raise PlanError(f"{where}: tables must be an array of tables ([[tables]])")
    base = {k: v for k, v in doc.items()}
    for k, v in base.items():
        if isinstance(v, (dict, list)):
            raise PlanError(f"{where}: {k!r} must be a single value here; put lists under [product]")
    _check_keys(base, where)
    _check_keys(product, f"{where}, [product]")
    base = _settings.rename_old_keys(base, where, PlanError)
    product = _settings.rename_old_keys(product, f"{where}, [product]", PlanError)
    for item in items:
        name, values = parse_item(item)
        name = next(iter(_settings.rename_old_keys({name: None}, f"-p {item}", PlanError)))
        product[name] = values
        base.pop(name, None)
    for k, v in product.items():
        if not isinstance(v, list) or not v:
            raise PlanError(f"{where}, [product]: {k!r} must be a non-empty list of values")
    explicit = [_settings.rename_old_keys(t, f"{where}, tables[{i}]", PlanError) for i, t in enumerate(tables or [{}])]
    for i, t in enumerate(explicit):
        _check_keys(t, f"{where}, tables[{i}]")
        both = sorted(set(t) & set(product))
        if both:
            raise PlanError(f"{where}, tables[{i}]: {', '.join(both)} also in the product; give each in one place")
    names = list(product)
    rows = []
    for t in explicit:
        for combo in itertools.product(*(product[n] for n in names)):
            rows.append({**base, **t, **dict(zip(names, combo))})
    return rows


# ---------------------------------------------------------------- one table of the plan


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        text = repr(v)
        return text[:-2] if text.endswith(".0") else text
    return str(v)


_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]+")


def _safe(text: str) -> str:
    return _UNSAFE.sub("-", text)


@dataclass
class Job:
    """One table of a sweep: its row, and the spec or the error that the row gives."""

    index: int
    row: dict[str, Any]
    name: str
    spec: Any = None
    error: str | None = None
    model: str | None = None
    parameters: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.spec is not None

    @property
    def cells(self) -> int:
        return int(self.spec.cells) if self.spec is not None else 0

    @property
    def nbytes(self) -> int:
        """The pixels' size (uncompressed)."""
        if self.spec is None:
            return 0
        if getattr(self.spec, "kind", "dense") == "factored":
            return int(self.spec.nbytes)
        return self.cells * len(self.spec.channels) * np.dtype(self.spec.dtype).itemsize


def spec_from_row(row: Mapping[str, Any]) -> tuple[Any, str, dict[str, Any], dict[str, Any]]:
    """(spec, model, parameters, settings) of a row: fibertab.tabulate.spec_from_settings, as ``fibertab export``."""
    row = _settings.rename_old_keys(row)
    r = _settings.spec_from_settings({k: v for k, v in row.items() if k in SETTINGS},
                                     {k: v for k, v in row.items() if k not in SETTINGS})
    return r.spec, r.model, r.parameters, r.settings


def table_name(spec: Any, settings: Mapping[str, Any]) -> str:
    """The file name of a table, from everything that defines it (stable across runs and plans:
    the same table gets the same name however the plan spells it)."""
    parts = [spec.model] + [f"{k}={_fmt(v)}" for k, v in spec.params.as_dict().items()]
    parts.append("x".join(str(a.count * (2 if a.folded else 1)) for a in spec.axes))
    if spec.fixed_height is not None:
        parts.append(f"H={_fmt(float(spec.fixed_height))}")
    if getattr(spec, "kind", "dense") == "factored":
        return _safe("_".join(parts + [spec.quantity, spec.precision, "factored"])) + ".exr"
    parts += [spec.quantity, spec.precision, str(settings["sampling"])]
    if spec.folded:
        parts.append("fold")
    return _safe("_".join(parts)) + ".exr"


def plan_jobs(rows: Sequence[Mapping[str, Any]]) -> list[Job]:
    """A :class:`Job` for every row; a row whose parameters are bad gets its error, and a row
    that gives the same table as an earlier one is dropped."""
    jobs: list[Job] = []
    seen: set[str] = set()
    for i, row in enumerate(rows):
        try:
            spec, model, params, settings = spec_from_row(row)
        except FibertabError as exc:
            ident = "invalid_" + _safe("_".join(f"{k}={_fmt(v)}" for k, v in sorted(row.items())) or "row")
            jobs.append(Job(i, dict(row), ident, error=str(exc)))
            continue
        name = table_name(spec, settings)
        if name in seen:
            continue
        seen.add(name)
        jobs.append(Job(i, dict(row), name, spec, None, model, params, settings))
    return jobs


def slab_ranges(spec: Any, slab_cells: int | None) -> list[tuple[int, int]]:
    """[(h0, h1), ...]: the H slices of each slab of a table, or one range for the whole table."""
    nh = spec.storage_shape[0]
    factored = getattr(spec, "kind", "dense") == "factored"  # small: never split
    if factored or slab_cells is None or spec.cells <= slab_cells or not spec.has_height_axis or nh < 2:
        return [(0, nh)]
    per_h = spec.cells // nh
    step = max(1, int(slab_cells) // per_h)
    return [(h, min(h + step, nh)) for h in range(0, nh, step)]


def slab_spec(spec: Any, h0: int, h1: int) -> Any:
    """The spec of the H slices h0 ≤ i < h1 of ``spec``: a contiguous block of its image rows."""
    from fibertab.axes import HEIGHT_AXIS, Axis
    from fibertab.tabulate import TableSpec

    axes = tuple(Axis(a.name, a.samples[h0:h1], a.sampling, a.domain, a.folded) if a.name == HEIGHT_AXIS else a
                 for a in spec.axes)
    return TableSpec(spec.model, spec.params, axes, spec.quantity, spec.precision, spec.fixed_height,
                     spec.channels)
