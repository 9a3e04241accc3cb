"""The yaw_torque effect: K = K_M / K_T differs.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry, yaw_column_candidate
from quadgs.analyzer.effects import (
    IV_LAG_TICKS,
    Candidate,
    Design,
    yaw_design,
    yaw_scale_implausible,
)
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_YAW_ARM] = e["k"]


DEFINITION = EffectDef(
    "yaw_torque",
    "K = K_M / K_T differs",
    "The rotors' reaction torque per newton of thrust is k instead of the nominal 0.026 m.",
    {"k": param(0.032, "m", 0.0, 0.2, (0.02, 0.04), "K_M / K_T")},
    _apply,
)


# ----------------------------------------------------------------- the analyzer's half
def yaw_reading_design(basis: Basis) -> Design:
    """The yaw gyro's reading as the column of a yaw-response scale, with its instruments.

    Like :func:`~quadgs.analyzer.effects.measured_rate_design` on ``r``, but instrumented by
    the reading :data:`~quadgs.analyzer.effects.IV_LAG_TICKS` ticks earlier and a constant
    only: beside a weak motor the nominal yaw rate is the trim the controller cancels, and
    as an instrument it put a share of the motor's own yaw column into this one.
    """
    key = ("yaw_reading",)
    if key not in basis.cache:
        rows = basis.channels["r"].rows
        reading = basis.flight.col["r"]
        lagged = np.maximum(rows - IV_LAG_TICKS, 0)
        basis.cache[key] = Design(
            [{"r": reading[rows]}], None, [{"r": reading[lagged]}, {"r": np.ones(len(rows))}]
        )
    return basis.cache[key]  # type: ignore[return-value]


@dataclass
class YawTorque(Candidate):
    """The rotors' reaction torque per newton of thrust, K = K_M / K_T, differs from 0.026 m:
    the yaw rate answers the motors' yaw moment by K / K_nominal."""

    def design(self, basis: Basis, theta: object) -> Design:
        return yaw_design(basis)

    def parameters(self, basis, theta, beta, se, theta_se):
        k0 = basis.params.rotor.yaw_arm_m
        return {"k": float(k0 * (1 + beta[0]))}, {"k": float(k0 * se[0])}

    def implausible(self, basis, theta, beta, se):
        return yaw_scale_implausible(beta[0])


@dataclass
class YawTorqueReading(YawTorque):
    """K differs, read on the yaw gyro's own reading: every yaw moment, the trim the
    controller holds against another effect's included, turns the vehicle by K / K_nominal
    of what the nominal model says, so the model misses ``1 - K_nominal / K`` of the rate."""

    def design(self, basis: Basis, theta: object) -> Design:
        return yaw_reading_design(basis)

    def parameters(self, basis, theta, beta, se, theta_se):
        k0 = basis.params.rotor.yaw_arm_m
        return {"k": float(k0 / (1 - beta[0]))}, {"k": float(k0 * se[0] / (1 - beta[0]) ** 2)}

    def implausible(self, basis, theta, beta, se):
        return yaw_scale_implausible(beta[0] / (1 - beta[0]))


def _candidates() -> list[Candidate]:
    # Alone it is the likelier reading of a yaw-rate scale: first of the yaw column.
    return [
        # An inertia found on every axis reads Iz at the mean of Ix's and Iy's scales, and
        # the yaw rate only K / Iz: the two are one ratio. A gyro scale reads its yaw gyro at
        # that mean too, which leaves K to this column. Beside a weak motor this column is
        # the trim the controller cancels, which it reads instead of K (multi-set flight 39:
        # K 8 % low for a nominal one, beside motor 2 at 0.92): the reading variant stands in.
        yaw_column_candidate(
            YawTorque, "yaw_torque", "", ("k",), excluded_by=("inertia", "motor_gain")
        ),
        yaw_column_candidate(
            YawTorqueReading, "yaw_torque", "reading", ("k",), excluded_by=("inertia",)
        ),
    ]


ANALYSIS = EffectAnalysis(
    "yaw_torque",
    _candidates,
    ("r",),
    "the yaw rate's answer to the motors' yaw moment, found by instrumental variables "
    "(no yaw command exists); beside a weak motor, whose trim the nominal yaw moment then "
    "carries, on the yaw gyro's own reading, mostly from the take-off turn",
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
