"""The accel_bias effect: accelerometer bias after calibration (temperature).

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Columns, Design
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams

# ---------------------------------------------------------------- the simulator's half
_ACC = (-0.5, 0.5)


def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_ACCEL_BIAS : plant.M_ACCEL_BIAS + 3] += (e["x"], e["y"], e["z"])


DEFINITION = EffectDef(
    "accel_bias",
    "accelerometer bias after calibration (temperature)",
    "The accelerometer's reading gains (x, y, z) m/s^2 after the boot calibration (thesis "
    "sign: +g on z at rest); the calibration at rest does not see it.",
    {
        "x": param(0.1, "m/s^2", -2.0, 2.0, _ACC, "x bias"),
        "y": param(0.1, "m/s^2", -2.0, 2.0, _ACC, "y bias"),
        "z": param(0.1, "m/s^2", -2.0, 2.0, _ACC, "z bias"),
    },
    _apply,
    neutral={"x": 0.0, "y": 0.0, "z": 0.0},
)


# ----------------------------------------------------------------- the analyzer's half
@dataclass
class AccelBias(Candidate):
    """Accelerometer bias (x, y, z) [m/s^2] after calibration: seen at rest on the floor,
    and in flight on z (x and y in flight are absorbed by the attitude estimate)."""

    def design(self, basis: Basis, theta: object) -> Design:
        cols: list[Columns] = []
        for axis in ("ax", "ay", "az"):
            c: Columns = {}
            rest = f"rest_{axis}"
            if rest in basis.channels:
                c[rest] = np.ones(basis.channels[rest].n)
            if axis == "az":
                c["az"] = np.ones(basis.channels["az"].n)
            cols.append(c)
        return Design(cols)

    def parameters(self, basis, theta, beta, se, theta_se):
        # An axis with no rest (x and y when the craft slid after landing) was not fitted:
        # it is not reported, rather than reported as a bias of 0.
        seen = [
            (n, float(b), float(s))
            for n, axis, b, s in zip(("x", "y", "z"), ("ax", "ay", "az"), beta, se, strict=True)
            if axis == "az" or f"rest_{axis}" in basis.channels
        ]
        return {n: b for n, b, _ in seen}, {n: s for n, _, s in seen}

    def implausible(self, basis, theta, beta, se):
        return "under 0.04 m/s^2" if np.max(np.abs(beta)) < 0.04 else ""


def _candidates() -> list[Candidate]:
    return [
        AccelBias(
            "accel_bias",
            "",
            ("x", "y", "z"),
            "az",
            "time",
            "a rest on the floor (motors off) after the flight shows the x and y bias",
            "accel",
        )
    ]


ANALYSIS = EffectAnalysis(
    "accel_bias",
    _candidates,
    ("az", "rest_ax", "rest_ay", "rest_az"),
    "the accelerometer at rest after the flight, and z in flight",
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
