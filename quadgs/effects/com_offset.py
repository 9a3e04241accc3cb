"""The com_offset effect: centre of mass off the axis.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Design
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    # Every point the kernels use is relative to the centre of mass.
    for base, count in ((plant.M_ROTOR_POS, 4), (plant.M_FEET_POS, 4), (plant.M_IMU_POS, 1)):
        for k in range(count):
            m[base + 3 * k] -= e["x"]
            m[base + 3 * k + 1] -= e["y"]


DEFINITION = EffectDef(
    "com_offset",
    "centre of mass off the axis",
    "The centre of mass sits (x, y) from the frame's centre in body axes, so the total "
    "thrust has a lever and the controller must hold a moment.",
    {
        "x": param(0.01, "m", -0.1, 0.1, (-0.02, 0.02), "forward offset"),
        "y": param(0.0, "m", -0.1, 0.1, (-0.02, 0.02), "rightward offset"),
    },
    _apply,
    neutral={"x": 0.0, "y": 0.0},
)


# ----------------------------------------------------------------- the analyzer's half
@dataclass
class ComOffset(Candidate):
    """The centre of mass sits (x, y) from the frame's centre: the thrust's lever changes."""

    def design(self, basis: Basis, theta: object) -> Design:
        if ("com",) not in basis.cache:
            ix, iy, _ = basis.params.body.inertia_kgm2
            total = basis.nominal.thrust_N.sum(axis=1)
            x_col = basis.dynamic_columns({"q": -total / iy})
            y_col = basis.dynamic_columns({"p": total / ix})
            basis.cache[("com",)] = [x_col, y_col]
        return Design(list(basis.cache[("com",)]))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"x": float(beta[0]), "y": float(beta[1])}, {"x": float(se[0]), "y": float(se[1])}

    def implausible(self, basis, theta, beta, se):
        return "under 2 mm" if np.hypot(beta[0], beta[1]) < 0.002 else ""


def _candidates() -> list[Candidate]:
    return [
        ComOffset(
            "com_offset",
            "",
            ("x", "y"),
            "q",
            "throttle",
            "a height step changes the total thrust and so a centre-of-mass offset's moment",
            "moment",
        )
    ]


ANALYSIS = EffectAnalysis(
    "com_offset",
    _candidates,
    ("p", "q"),
    "a constant moment that scales with the total thrust",
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
