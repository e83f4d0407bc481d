"""The layouts that the host and the kernels share, defined here once and handed to the kernels
as ``-D`` defines (``FT_<prefix>_<SLOT>`` offsets and the total length): the run-time argument
block every kernel reads (kernels/fibertab.h ``ft_args``), the (θ_L, θ_V) pair data and the
triple header of the fast kernel (kernels/ft_tab.h). A kernel indexes them only through these
names, so a slot moved here moves in the kernels too; tests/test_kernel_layout.py reads each
back from a built kernel."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Mapping

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Layout:
    """Named float slots in order; a slot may span several floats (``(name, count)``)."""

    prefix: str  # the defines' prefix: FT_<prefix>_<NAME>
    length_name: str  # the define of the total length
    slots: tuple[tuple[str, int], ...]

    @cached_property
    def offsets(self) -> dict[str, int]:
        out, at = {}, 0
        for name, count in self.slots:
            out[name] = at
            at += count
        return out

    @cached_property
    def size(self) -> int:
        return sum(count for _, count in self.slots)

    @cached_property
    def _counts(self) -> dict[str, int]:
        return dict(self.slots)

    def defines(self) -> dict[str, int]:
        d = {f"FT_{self.prefix}_{name.upper()}": off for name, off in self.offsets.items()}
        d[self.length_name] = self.size
        return d

    def pack(self, values: Mapping[str, object]) -> NDArray[np.float32]:
        """One block of float32 from ``values`` by slot name (missing slots are 0; an array
        slot takes up to its count of values)."""
        unknown = set(values) - set(self.offsets)
        if unknown:
            raise KeyError(f"no slots {sorted(unknown)} in the {self.prefix} layout")
        out = np.zeros(self.size, np.float32)
        counts = self._counts
        for name, v in values.items():
            arr = np.atleast_1d(np.asarray(v, dtype=np.float64))
            if arr.size > counts[name]:
                raise ValueError(f"slot {name} holds {counts[name]} floats, got {arr.size}")
            off = self.offsets[name]
            out[off:off + arr.size] = arr
        return out


#: nodes and piece boundaries the argument block can hold for the per-cell quadrature rule
RULE_NODES_CAP = 8
RULE_BREAKS_CAP = 4
#: r samples per pass over a triple's nodes in the factored kernel (kernels/ft_factored.h
#: FT_R_BLOCK, its private accumulators): the factored default's 30 and the 64 MB table's 20 in
#: one pass (16 at a time cost the 20-sample table 20 %); the host pads the r samples by as many
#: (fibertab/tabulate/factored.py), so that the loop over them has this constant length
R_BLOCK = 32
#: coefficients of the fast kernels' log2(1 − x)/x polynomial (n > 128; fitted per n)
LOG1P_TERMS = 8

#: the run-time argument block of every kernel (kernels/fibertab.h ft_args, ft_unpack)
ARGS = Layout("A", "FT_A_LEN", (
    ("n", 1), ("p0", 1), ("p1", 1),          # the exponent and the model's parameters
    ("blinn", 1), ("spec_cos", 1), ("brdf", 1),
    ("mode", 1), ("n_int", 1), ("b_min", 1), ("x_cut", 1), ("log1p_n", 1), ("log1p_c", LOG1P_TERMS),  # the power
    ("q_n", 1), ("q_nb", 1), ("q_x", RULE_NODES_CAP), ("q_w", RULE_NODES_CAP), ("q_b", RULE_BREAKS_CAP),
    ("shared", 1), ("w0", 1), ("k_max", 1),  # the fast kernel's shared nodes
))

#: one (θ_L, θ_V) pair of the fast kernel (kernels/ft_tab.h ft_tabulate_main): the angles,
#: L_T = sin θ_L, ρ_L = cos θ_L, V_T, ρ_V, x0 = 1 − cos(θ_L + θ_V), A2 = 2 ρ_L ρ_V, and the
#: pair's diffuse for models without a profile (Model.pair_diffuse)
PAIR = Layout("P", "FT_PAIR", tuple((name, 1) for name in (
    "theta_l", "theta_v", "l_t", "rho_l", "v_t", "rho_v", "x0", "a2", "diffuse")))


def header(n_arcs: int) -> Layout:
    """A (H, φ_L, φ_E) triple's header in the fast kernel (kernels/ft_tab.h ft_setup_triple):
    J/(P cos φ_E), 1/cos φ_L, φ_L, φ_E, 1/(P cos φ_E), the lit-and-visible floor length over
    P cos φ_E, then (a, b) of each arc's visible-and-lit interval."""
    return Layout("H", "FT_HDR", (("jn", 1), ("inv_cl", 1), ("phi_l", 1), ("phi_e", 1),
                                  ("inv_den", 1), ("floor", 1), ("seg", 2 * n_arcs)))
