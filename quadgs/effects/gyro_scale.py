"""The gyro_scale effect: gyro scale factor error.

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
    Columns,
    Design,
    every_axis_rate_design,
    gravity_reference,
    take_off_turn_deg,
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
#: The largest fractional scale error [1] a gyro is read with (the realistic range is
#: 0.95-1.15): beyond it the column carries another effect's shape.
GYRO_SCALE_MAX_ERROR = 0.25


def _no_turn(basis: Basis) -> bool:
    """True when the take-off turn spans under :data:`TURN_MIN_SPAN_DEG` (or there is none)."""
    return take_off_turn_deg(basis) < TURN_MIN_SPAN_DEG


def rates_only(basis: Basis) -> bool:
    """True when this flight cannot tell a gyro scale from an inertia at all: no gravity
    reference (:func:`gravity_reference`) for the roll and pitch tilt and no take-off turn
    for the compass to read the yaw gyro's scale by."""
    return not gravity_reference(basis) and _no_turn(basis)


def _turn_column(basis: Basis) -> np.ndarray:
    """The gyro-integrated yaw over the take-off turn [deg]: what the compass leaves of it,
    against the gyro's yaw, is ``(1 - 1 / scale)`` times it for a yaw gyro's scale."""
    return basis.psi_gyro_deg[basis.channels["heading_turn"].rows]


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

    In the rate channels the same column as an inertia error: the reading itself, which is
    scale times the true rate (:func:`~quadgs.analyzer.effects.measured_rate_design`), so
    that another moment in the model (a blade-flapping moment, a trimmed weak motor) does not
    carry the column away. Two readings separate the two: the gyro-integrated tilt is scale
    times the tilt that the (gravity-reading) x and y accelerometers see, and where the
    vehicle turns at take-off (:data:`TURN_MIN_SPAN_DEG`) the gyro-integrated yaw is the yaw
    gyro's scale times the compass's turn, read here at the mean of the roll and pitch
    scales (z); with an inertia error both agree.
    """

    def design(self, basis: Basis, theta: object) -> Design:
        # The yaw gyro at the roll and pitch gyros' mean scale reads the yaw rate too: left
        # out, a yaw torque beside the scale took the yaw gyro's share (flight 19: K read
        # 0.0230 for 0.0217 under a scale of 1.048; flight 12 a false K 8 % high).
        rates = every_axis_rate_design(basis)
        x_axis, y_axis = dict(rates.linear[0]), dict(rates.linear[1])
        if not _no_turn(basis):
            # The yaw gyro's share of the turn at the roll and pitch gyros' mean scale: an
            # inertia turns the vehicle differently but the compass and the gyro alike. In
            # the rates the two are one column and the accelerometers read the tilt's share
            # only to +-0.02-0.11 on the standard set; a 70 deg turn reads it to +-0.01.
            half = 0.5 * _turn_column(basis)
            x_axis["heading_turn"] = half
            y_axis["heading_turn"] = half
        if gravity_reference(basis):
            # Only a gravity-reading accelerometer holds the gyro integral: a specific-force
            # one reads no tilt (a drag's force is the tilt low-passed with m / c: on 40 s
            # of doublets beside a drag of c = 0.25 that low-passed column read the scale to
            # +-0.2 to +-0.5), and the gravity column fitted what the drag model leaves
            # (+0.18 on both a gyro scale of 1.1 and an inertia of 1.15).
            tilt = _tilt_highpass(basis)
            x_axis["ay"] = tilt["ay"]
            y_axis["ax"] = tilt["ax"]
        return Design([x_axis, y_axis], None, rates.instruments)

    def parameters(self, basis, theta, beta, se, theta_se):
        # The reading is scale x the true rate, which the nominal model misses by the
        # reading's (1 - 1 / scale): the coefficient.
        names = ("x", "y")
        out = {n: float(1 / (1 - b)) for n, b in zip(names, beta, strict=True)}
        unc = {n: float(s / (1 - b) ** 2) for n, b, s in zip(names, beta, se, strict=True)}
        # The yaw rate and, where the vehicle turns, the turn read the yaw gyro at the mean
        # of the other two.
        mean = float(np.mean(beta))
        out["z"], unc["z"] = float(1 / (1 - mean)), float("nan")
        return out, unc

    def implausible(self, basis, theta, beta, se):
        error = np.abs(1 / (1 - np.minimum(beta, 0.9)) - 1)
        if np.max(error) > GYRO_SCALE_MAX_ERROR:
            return f"a scale error over {100 * GYRO_SCALE_MAX_ERROR:.0f} % is not a gyro's"
        return "every axis within 2 %" if np.max(error) < 0.02 else ""


#: Heading span [deg] the take-off turn must cover for the compass to show a yaw gyro's scale
#: (the span from which a heading-dependent compass error is looked for, too).
TURN_MIN_SPAN_DEG = 30.0


@dataclass
class GyroScaleZ(Candidate):
    """The yaw gyro's scale factor differs: the measured yaw rate is scale x rate.

    In the yaw rate the same column as a different Iz or yaw torque; the compass separates
    them where the heading turns through :data:`TURN_MIN_SPAN_DEG` or more (the take-off
    turn of a vehicle set down facing away from north): it reads the true turn, while the
    gyro-integrated yaw is scale times it, so against the gyro's yaw the compass leaves
    ``(1 - 1 / scale)`` of it. That column is linear in the scale at the linearisation point
    ``theta`` (refined to the fitted scale).
    """

    def design(self, basis: Basis, theta: object) -> Design:
        yaw = yaw_design(basis)
        # Without a turn (a north start) the column is the yaw's small wobble, which shows
        # no scale but lets the compass's own errors (its whole-degree reading) pass for one.
        if _no_turn(basis):
            return yaw
        psi = _turn_column(basis)
        s0 = 1.0 if theta is None else float(theta)  # type: ignore[arg-type]
        # 1 - 1/s = (1 - 1/s0) + (s - s0) / s0^2 to first order; its coefficient is s - 1.
        linear = [{**yaw.linear[0], "heading_turn": psi / s0**2}]
        offset = {"heading_turn": psi * (s0 - 1.0) ** 2 / s0**2} if s0 != 1.0 else None
        return Design(linear, offset, yaw.instruments)

    def refine(self, theta, beta):
        return float(np.clip(1.0 + beta[0], 0.5, 2.0))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"z": float(1 + beta[0])}, {"z": float(se[0])}

    def implausible(self, basis, theta, beta, se):
        if abs(beta[0]) > GYRO_SCALE_MAX_ERROR:
            return (
                f"a yaw gyro scale of {1 + beta[0]:.2f}: a scale error over "
                f"{100 * GYRO_SCALE_MAX_ERROR:.0f} % is not a gyro's"
            )
        return yaw_scale_implausible(beta[0])

    def sim_spec(self, params):
        return [f"gyro_scale:x=1,y=1,z={params['z']:.6g}"]


def _candidates() -> list[Candidate]:
    return [
        GyroScale("gyro_scale", "", ("x", "y", "z"), "p", "tilt", MOMENT_HINT, "moment"),
        # Beside a weak motor the nominal yaw column is the trim the controller cancels
        # (multi-set flight 39: z = 0.916 for a true 1.045 beside motor 2 at 0.92).
        yaw_column_candidate(GyroScaleZ, "gyro_scale", "z", ("z",), excluded_by=("motor_gain",)),
    ]


ANALYSIS = EffectAnalysis(
    "gyro_scale",
    _candidates,
    ("p", "q", "r", "ax", "ay", "heading_turn"),
    "the gyro-integrated tilt against the accelerometers' view of it: needs roll or pitch "
    "motion; and the yaw gyro against the compass, whose take-off turn (from a start facing "
    "away from north) the gyro-integrated yaw gets wrong by the scale: the every-axis "
    "candidate reads it at the roll and pitch gyros' mean scale, which is what tells it from "
    "an inertia",
    excludes=("inertia",),
    preferred_over=("inertia",),
    ties=(Tie("inertia", attitude_doublets, unrevealed=rates_only),),
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
