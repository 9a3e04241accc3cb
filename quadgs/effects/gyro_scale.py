"""The gyro_scale effect: gyro scale factor error.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import (
    MOMENT_HINT,
    YAW_COLUMN,
    YAW_HINT,
    EffectAnalysis,
    Entry,
    Tie,
)
from quadgs.analyzer.effects import (
    Candidate,
    Columns,
    Design,
    rate_column,
    yaw_design,
    yaw_scale_implausible,
)
from quadgs.analyzer.experiments import attitude_doublets
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams

# ---------------------------------------------------------------- the simulator's half
_GYRO_SCALE = (0.95, 1.15)


def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_GYRO_SCALE : plant.M_GYRO_SCALE + 3] *= (e["x"], e["y"], e["z"])


DEFINITION = EffectDef(
    "gyro_scale",
    "gyro scale factor error",
    "Each gyro reads scale x its rate.",
    {
        "x": param(1.05, "", 0.5, 2.0, _GYRO_SCALE, "roll gyro scale"),
        "y": param(1.05, "", 0.5, 2.0, _GYRO_SCALE, "pitch gyro scale"),
        "z": param(1.05, "", 0.5, 2.0, _GYRO_SCALE, "yaw gyro scale"),
    },
    _apply,
    neutral={"x": 1.0, "y": 1.0, "z": 1.0},
)


# ----------------------------------------------------------------- the analyzer's half
def _tilt_highpass(basis: Basis) -> Columns:
    """The gyro-integrated tilt above the reference's level time constant, as the x and y
    accelerometer channels see a fractional error of it [m/s^2 per unit fraction]."""
    if ("tilt_hp",) not in basis.cache:
        g = basis.params.body.gravity_mps2
        phr, thr = basis.tilt_reference()
        cos_tilt = np.cos(phr) * np.cos(thr)
        out = {}
        for name, angle, factor in (("ax", thr, g * np.cos(thr)), ("ay", phr, -g * cos_tilt)):
            # The reference's low-pass part follows the EKF, which the accelerometer holds
            # right at low frequency; above it the integral carries the gyro's scale.
            hp = angle - basis.level_lowpass(angle)
            out[name] = basis.at_rows(name, factor * hp)
        basis.cache[("tilt_hp",)] = out
    return basis.cache[("tilt_hp",)]  # type: ignore[return-value]


@dataclass
class GyroScale(Candidate):
    """Measured rate = scale x rate, per axis.

    In the rate channels the same column as an inertia error; the accelerometers separate
    them: the gyro-integrated tilt is scale times the tilt that the (gravity-reading) x and
    y accelerometers see, while with an inertia error the two agree.
    """

    def design(self, basis: Basis, theta: object) -> Design:
        tilt = _tilt_highpass(basis)
        return Design(
            [
                {"p": rate_column(basis, "p"), "ay": tilt["ay"]},
                {"q": rate_column(basis, "q"), "ax": tilt["ax"]},
            ]
        )

    def parameters(self, basis, theta, beta, se, theta_se):
        names = ("x", "y")
        out = {n: float(1 + b) for n, b in zip(names, beta, strict=True)}
        unc = {n: float(s) for n, s in zip(names, se, strict=True)}
        out["z"], unc["z"] = 1.0, float("nan")
        return out, unc

    def implausible(self, basis, theta, beta, se):
        if np.max(np.abs(beta)) > 0.25:
            return "a scale error over 25 % is not a gyro's"
        return "every axis within 2 %" if np.max(np.abs(beta)) < 0.02 else ""


@dataclass
class GyroScaleZ(Candidate):
    """The yaw gyro's scale factor differs: the measured yaw rate is scale x rate."""

    def design(self, basis: Basis, theta: object) -> Design:
        return yaw_design(basis)

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"z": float(1 + beta[0])}, {"z": float(se[0])}

    def implausible(self, basis, theta, beta, se):
        return yaw_scale_implausible(beta[0])

    def sim_spec(self, params):
        return [f"gyro_scale:x=1,y=1,z={params['z']:.6g}"]


def _candidates() -> list[Candidate]:
    return [
        GyroScale("gyro_scale", "", ("x", "y", "z"), "p", "tilt", MOMENT_HINT, "moment"),
        GyroScaleZ(
            "gyro_scale", "z", ("z",), "r", "throttle", YAW_HINT, "moment", shared_column=YAW_COLUMN
        ),
    ]


ANALYSIS = EffectAnalysis(
    "gyro_scale",
    _candidates,
    ("p", "q", "r", "ax", "ay"),
    "the gyro-integrated tilt against the accelerometers' view of it: needs roll or pitch motion",
    excludes=("inertia",),
    preferred_over=("inertia",),
    ties=(Tie("inertia", attitude_doublets),),
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
