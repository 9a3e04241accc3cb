"""The accel_specific_force effect: the accelerometer reads specific force, not gravity.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Design, specific_force_offset
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_SPECIFIC_FORCE] = 1.0


DEFINITION = EffectDef(
    "accel_specific_force",
    "the accelerometer reads specific force, not gravity",
    "The accelerometer reads thrust over mass on z and about zero on x and y in hover "
    "(eq 4.11) instead of gravity in body axes (eq 4.13), the firmware's assumption.",
    {},
    _apply,
)


# ----------------------------------------------------------------- the analyzer's half
@dataclass
class AccelSpecificForce(Candidate):
    """The accelerometer reads specific force (eq 4.11): thrust over mass on z, about zero
    on x and y, instead of gravity in body axes (eq 4.13).

    The x and y channels compare the reading with the gyro-integrated tilt, which the
    accelerometer does not fool (the EKF's attitude it does).

    The reading is one sensor's on all three axes, so x and y and z must each show it
    (``offset_parts``). Beside blade flapping and a drifting gyro the x and y channels alone
    gained 200 to 400 from the offset at a factor near 1 (standard-set flights 7, 12, 15,
    24, none with this effect), while z gave it a factor of 0.09 to 0.23 (+- 0.05); a
    specific-force accelerometer gives z 1.04 +- 0.05 (flight 10)."""

    def design(self, basis: Basis, theta: object) -> Design:
        return Design([], specific_force_offset(basis, float("inf")))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {}, {}

    def sim_spec(self, params):
        return ["accel_specific_force"]


def _candidates() -> list[Candidate]:
    return [
        AccelSpecificForce(
            "accel_specific_force",
            "",
            (),
            "ax",
            "throttle",
            "height steps make the thrust, and a specific-force reading, change",
            "accel",
            offset_parts=(("ax", "ay"), ("az",)),
        )
    ]


ANALYSIS = EffectAnalysis(
    "accel_specific_force",
    _candidates,
    ("ax", "ay", "az"),
    "the accelerometers' x and y reading no tilt and z reading thrust over mass",
    excludes=("drag",),
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
