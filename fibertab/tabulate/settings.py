"""A table's settings (what ``fibertab export``'s options and a sweep plan's keys say) → its :class:`TableSpec`.

One vocabulary, one meaning: ``fibertab export``, the sweep plans and ``fibertab sweep -p`` all
go through :func:`spec_from_settings`. A setting that counts samples says so
(``theta_l_samples``, as ``export --theta-l-samples``): ``theta_l`` alone is an angle in
degrees wherever a command takes one (``plot --theta-l 30``).

The plans of 0.2.0 named the counts ``theta_l`` … ``phi_e``; :func:`rename_old_keys` still reads
those names, as the counts they always were, with a :class:`FutureWarning` naming the new key.
They are accepted rather than refused because a key of an old plan has exactly one reading (a
count: a plan takes no angles), so an old plan keeps making the same tables under the same names;
the warning makes the new spelling the one people copy. They go in 0.4.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from fibertab.errors import ParameterError

#: the settings of a table, with their types (every other key of a plan is a model parameter)
SETTINGS: dict[str, type] = {
    "model": str, "resolution": int, "theta_l_samples": int, "phi_l_samples": int, "theta_v_samples": int,
    "phi_e_samples": int, "heights": int, "height": float, "quantity": str, "precision": str, "sampling": str,
    "fold": bool, "factored": bool, "r_samples": int,
}
#: sample-count setting → the axis it counts
SAMPLE_COUNTS: dict[str, str] = {"theta_l_samples": "theta_l", "phi_l_samples": "phi_l",
                                 "theta_v_samples": "theta_v", "phi_e_samples": "phi_e"}
#: the 0.2.0 plan keys → their names now (read with a FutureWarning)
OLD_KEYS: dict[str, str] = {axis: setting for setting, axis in SAMPLE_COUNTS.items()}


def rename_old_keys(mapping: Mapping[str, Any], where: str = "the plan",
                    error: type[ParameterError] = ParameterError) -> dict[str, Any]:
    """``mapping`` with the 0.2.0 sample-count keys (``theta_l`` …) renamed, one FutureWarning each
    (``error``: what to raise for an old and a new key of one setting)."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        new = OLD_KEYS.get(key)
        if new is None:
            out[key] = value
            continue
        if new in mapping:
            raise error(f"{where}: {key!r} and {new!r} are the same setting; give {new!r} only")
        warnings.warn(f"{where}: {key!r} is now {new!r} (a number of samples; {key} alone is an angle "
                      f"elsewhere); the old key goes in fibertab 0.4", FutureWarning, stacklevel=2)
        out[new] = value
    return out


def coerce(name: str, value: Any, want: type, what: str = "setting") -> Any:
    """``value`` as type ``want`` (a whole float as an int, an int as a float), or a ParameterError."""
    if want is bool:
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
    elif want is int:
        if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
            return int(value)
        if isinstance(value, float) and value.is_integer():
            return int(value)
    elif want is float:
        if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
            return float(value)
    elif isinstance(value, str):
        return value
    raise ParameterError(f"{what} {name!r}: {value!r} is not a valid {want.__name__}")


@dataclass(frozen=True)
class Resolved:
    """A table's spec, with its model, every parameter and every setting spelled out (defaults filled in)."""

    spec: Any
    model: str
    parameters: dict[str, Any]
    settings: dict[str, Any]


def spec_from_settings(settings: Mapping[str, Any], parameters: Mapping[str, Any] | None = None) -> Resolved:
    """The table that ``settings`` (keys of :data:`SETTINGS`; None or absent: the default) and
    model ``parameters`` describe, through :func:`fibertab.tabulate.make_spec`.

    ``resolution`` gives every angle axis' count that its ``*_samples`` setting leaves out; a
    count given is used as it is (0 is refused like any count outside [2, 4096], never read as
    "the default").
    """
    from fibertab.models import DEFAULT_MODEL, get_model
    from fibertab.tabulate.spec import DEFAULT_SAMPLING, make_spec

    unknown = sorted(set(settings) - set(SETTINGS))
    if unknown:
        raise ParameterError(f"unknown setting {', '.join(map(repr, unknown))}; the settings are: {', '.join(SETTINGS)}")
    given = {k: coerce(k, v, SETTINGS[k]) for k, v in settings.items() if v is not None}
    model = get_model(given.get("model", DEFAULT_MODEL))
    names = model.params_type.names()
    defaults = model.params_type()
    values = {}
    for k, v in (parameters or {}).items():
        if k not in names:
            raise ParameterError(f"model {model.name} has no parameter {k!r}; its parameters are: {', '.join(names)}")
        values[k] = coerce(k, v, type(getattr(defaults, k)), f"parameter of {model.name}")
    if "height" in given and not model.has_height:
        raise ParameterError(f"model {model.name} has no topology height; height applies to hast2006")
    r = given.get("resolution")
    if given.get("factored", False):  # docs/FORMAT.md §13: no θ axes, Chebyshev φ, nothing folded
        for k in ("theta_l_samples", "theta_v_samples", "sampling", "fold"):
            if k in given and (k != "fold" or given[k]):
                raise ParameterError(f"setting {k!r} does not apply to a factored table (factored = true)")
        spec = make_spec(model.name, model.params_type.from_mapping(values, model.name),
                         phi_l=given.get("phi_l_samples", r), phi_e=given.get("phi_e_samples", r),
                         heights=given.get("heights"), height=given.get("height"),
                         quantity=given.get("quantity", "intensity"), precision=given.get("precision", "float"),
                         factored=True, r_samples=given.get("r_samples"))
        fac: dict[str, Any] = {"quantity": spec.quantity, "precision": spec.precision, "factored": True}
        for a in spec.axes:
            fac[{"H": "heights", "r": "r_samples"}.get(a.name, OLD_KEYS.get(a.name, a.name))] = a.count
        if spec.fixed_height is not None:
            fac["height"] = spec.fixed_height
        return Resolved(spec, model.name, spec.params.as_dict(), fac)
    if "r_samples" in given:
        raise ParameterError("setting 'r_samples' applies to factored tables only (factored = true)")
    counts = {axis: given.get(setting, r) for setting, axis in SAMPLE_COUNTS.items()}
    sampling = given.get("sampling", DEFAULT_SAMPLING)
    spec = make_spec(model.name, model.params_type.from_mapping(values, model.name), **counts,
                     heights=given.get("heights"), height=given.get("height"),
                     quantity=given.get("quantity", "intensity"), precision=given.get("precision", "float"),
                     fold=given.get("fold", False), sampling=sampling)
    resolved: dict[str, Any] = {"quantity": spec.quantity, "precision": spec.precision, "sampling": sampling,
                                "fold": bool(spec.folded)}
    for a in spec.axes:
        count = a.count * (2 if a.folded else 1)
        resolved["heights" if a.name == "H" else OLD_KEYS.get(a.name, a.name)] = count
    if spec.fixed_height is not None:
        resolved["height"] = spec.fixed_height
    return Resolved(spec, model.name, spec.params.as_dict(), resolved)


def shape_label(spec: Any) -> str:
    """A table's axes for a log line: ``32x32x32x32``, and for a folded table what is stored,
    ``32x32x32x32 (folded: 16x16x32x32 stored)``."""
    if getattr(spec, "kind", "dense") == "factored":
        return "x".join(str(a.count) for a in spec.axes) + " (factored)"
    full = "x".join(str(a.count * (2 if a.folded else 1)) for a in spec.axes)
    if not spec.folded:
        return full
    return f"{full} (folded: {'x'.join(str(a.count) for a in spec.axes)} stored)"
