"""The inertia effect: inertia differs.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import (
    MOMENT_HINT,
    EffectAnalysis,
    Entry,
    Tie,
    yaw_column_candidate,
)
from quadgs.analyzer.effects import (
    Candidate,
    Design,
    every_axis_rate_design,
    yaw_design,
    yaw_scale_implausible,
)
from quadgs.analyzer.experiments import attitude_doublets
from quadgs.analyzer.model import Basis
from quadgs.effects.gyro_scale import rates_only
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    for k, axis in enumerate(("ix", "iy", "iz")):
        i = plant.M_INERTIA + k
        m[i] = e[axis] if e[axis] > 0 else m[i] * e["scale"]


DEFINITION = EffectDef(
    "inertia",
    "inertia differs",
    "The moments of inertia are the nominal ones times scale, or ix, iy, iz where given: "
    "the angular response to a moment changes by I_nominal / I.",
    {
        "scale": param(1.2, "", 0.2, 5.0, (0.8, 1.3), "factor on every axis"),
        "ix": param(0.0, "kg m^2", 0.0, 0.1, None, "roll inertia (0: scale x nominal)"),
        "iy": param(0.0, "kg m^2", 0.0, 0.1, None, "pitch inertia (0: scale x nominal)"),
        "iz": param(0.0, "kg m^2", 0.0, 0.1, None, "yaw inertia (0: scale x nominal)"),
    },
    _apply,
    neutral={"scale": 1.0, "ix": 0.0, "iy": 0.0, "iz": 0.0},
)


# ----------------------------------------------------------------- the analyzer's half
@dataclass
class Inertia(Candidate):
    """Ix, Iy, Iz differ (the angular response to a moment scales by I_nominal / I).

    The rate channels' column is the reading itself
    (:func:`~quadgs.analyzer.effects.measured_rate_design`): every moment, the nominal ones
    and those of other effects, turns the vehicle by I_nominal / I of what the nominal
    model says, so the nominal model misses ``1 - I / I_nominal`` of the true rate.
    """

    def design(self, basis: Basis, theta: object) -> Design:
        # Iz at the mean of Ix's and Iy's scales, as the gyro scale's yaw gyro is read: the
        # yaw reading then weighs the two alike and a yaw torque is judged beside the scale.
        return every_axis_rate_design(basis)

    def parameters(self, basis, theta, beta, se, theta_se):
        nominal = basis.params.body.inertia_kgm2
        out, unc = {}, {}
        for name, i0, b, s in zip(("ix", "iy"), nominal[:2], beta, se, strict=True):
            out[name] = float(i0 * (1 - b))
            unc[name] = float(i0 * s)
        out["iz"], unc["iz"] = float(nominal[2] * (1 - np.mean(beta))), float("nan")
        return out, unc

    def implausible(self, basis, theta, beta, se):
        if np.max(beta) > 0.5 or np.min(beta) < -1.0:
            return "an inertia off by more than a factor 2"
        return "every axis within 2 %" if np.max(np.abs(beta)) < 0.02 else ""


@dataclass
class InertiaZ(Candidate):
    """Iz differs: the yaw rate answers the yaw moment by Iz_nominal / Iz."""

    def design(self, basis: Basis, theta: object) -> Design:
        return yaw_design(basis)

    def parameters(self, basis, theta, beta, se, theta_se):
        iz0 = basis.params.body.inertia_kgm2[2]
        return {"iz": float(iz0 / (1 + beta[0]))}, {"iz": float(iz0 * se[0] / (1 + beta[0]) ** 2)}

    def implausible(self, basis, theta, beta, se):
        return yaw_scale_implausible(beta[0])

    def sim_spec(self, params):
        return [f"inertia:scale=1,iz={params['iz']:.6g}"]


_GYRO = ("p", "q", "r")


def _candidates() -> list[Candidate]:
    return [
        Inertia("inertia", "", ("ix", "iy", "iz"), "p", "tilt", MOMENT_HINT, "moment"),
        # Beside a weak motor the nominal yaw column is the trim the controller cancels.
        yaw_column_candidate(InertiaZ, "inertia", "z", ("iz",), excluded_by=("motor_gain",)),
    ]


ANALYSIS = EffectAnalysis(
    "inertia",
    _candidates,
    _GYRO,
    "the angular response to the motors' moments: needs roll or pitch motion",
    excludes=("gyro_scale",),
    ties=(Tie("gyro_scale", attitude_doublets, unrevealed=rates_only),),
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
