"""The inertia effect: inertia differs.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import MOMENT_HINT, YAW_COLUMN, YAW_HINT, EffectAnalysis, Entry
from quadgs.analyzer.effects import (
    Candidate,
    Design,
    measured_rate_design,
    yaw_design,
    yaw_scale_implausible,
)
from quadgs.analyzer.fit import prepare_channel
from quadgs.analyzer.model import Basis
from quadgs.effects.gyro_scale import TURN_MIN_SPAN_DEG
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
_AXES = ("ix", "iy", "iz")
#: Standard errors within which the take-off turn's share must match an every-axis
#: inertia's coefficient, and by which it must differ from 0, to read as a gyro scale.
TURN_SCALE_SE = 3.0


def turn_share(basis: Basis) -> tuple[float, float] | None:
    """The share of the take-off turn the compass leaves against the gyro-integrated yaw.

    A yaw gyro reading scale s times the rate integrates s times the turn the compass
    reads, which leaves ``1 - 1 / s`` of the gyro's yaw: the coefficient a gyro scale puts
    on the rate readings. An inertia leaves the turn alone (both sensors see the true turn:
    0.005 of a 70 deg turn with an inertia of 1.14, 0.076 with a gyro scale of 1.08).
    Least squares on the prepared take-off channel; None where the turn spans under
    :data:`~quadgs.effects.gyro_scale.TURN_MIN_SPAN_DEG`. Returns (share, standard error).
    """
    key = ("turn_share",)
    if key not in basis.cache:
        turn = basis.channels.get("heading_turn")
        found = None
        if turn is not None and turn.n > 20:
            psi = basis.psi_gyro_deg[turn.rows]
            if np.ptp(np.percentile(psi, [2, 98])) >= TURN_MIN_SPAN_DEG:
                prep = prepare_channel(turn)
                x, y = prep.apply(psi), prep.apply(turn.y)
                share = float(x @ y / (x @ x))
                e = y - share * x
                found = share, float(np.sqrt(e @ e / max(len(e) - 1, 1) / (x @ x)))
        basis.cache[key] = found
    return basis.cache[key]  # type: ignore[return-value]


@dataclass
class Inertia(Candidate):
    """Ix, Iy, Iz differ (the angular response to a moment scales by I_nominal / I).

    The rate channels' column is the reading itself
    (:func:`~quadgs.analyzer.effects.measured_rate_design`): every moment, the nominal ones
    and those of other effects, turns the vehicle by I_nominal / I of what the nominal
    model says, so the nominal model misses ``1 - I / I_nominal`` of the true rate.
    """

    def design(self, basis: Basis, theta: object) -> Design:
        return measured_rate_design(basis, ("p", "q"))

    def parameters(self, basis, theta, beta, se, theta_se):
        nominal = basis.params.body.inertia_kgm2
        out, unc = {}, {}
        for name, i0, b, s in zip(("ix", "iy"), nominal[:2], beta, se, strict=True):
            out[name] = float(i0 * (1 - b))
            unc[name] = float(i0 * s)
        out["iz"], unc["iz"] = float(nominal[2]), float("nan")
        return out, unc

    def implausible(self, basis, theta, beta, se):
        if np.max(beta) > 0.5 or np.min(beta) < -1.0:
            return "an inertia off by more than a factor 2"
        return "every axis within 2 %" if np.max(np.abs(beta)) < 0.02 else ""


@dataclass
class InertiaAll(Candidate):
    """Every moment of inertia is ``scale`` times the nominal (the airframe's mass spread).

    One coefficient, ``1 - scale``, on the roll, pitch and yaw readings
    (:func:`~quadgs.analyzer.effects.measured_rate_design`): each axis misses that share of
    its true rate. Fitted on roll and pitch alone, the scale lost to a slower motor on all
    four rotors, whose closed-loop rate error is the controller's rate feedback and which
    also slows the yaw moment: on multi-set flight 17 (scale 1.14) the motor lag gained 949
    (84 of it in the yaw rate) against the two-axis inertia's 942, and once accepted it left
    the inertia 6. The yaw rate is the evidence that the lag only stands in for.
    """

    def design(self, basis: Basis, theta: object) -> Design:
        key = ("inertia_all",)
        if key not in basis.cache:
            rates = measured_rate_design(basis, ("p", "q", "r"))
            column = {name: v for part in rates.linear for name, v in part.items()}
            basis.cache[key] = Design([column], None, rates.instruments)
        return basis.cache[key]  # type: ignore[return-value]

    def parameters(self, basis, theta, beta, se, theta_se):
        nominal = basis.params.body.inertia_kgm2
        out = {n: float(i0 * (1 - beta[0])) for n, i0 in zip(_AXES, nominal, strict=True)}
        unc = {n: float(i0 * se[0]) for n, i0 in zip(_AXES, nominal, strict=True)}
        return out, unc

    def implausible(self, basis, theta, beta, se):
        if not -1.0 <= beta[0] <= 0.5:
            return "an inertia off by more than a factor 2"
        if abs(beta[0]) < 0.02:
            return "within 2 %"
        # The yaw reading's share is a gyro scale's as well, which the roll and pitch gyro
        # scale leaves to its z variant: on rates alone this candidate took the name of a
        # gyro scale of 1.12 on standard-set flight 32 (set down at -145 deg), and a
        # soft-iron compass error stood in for the turn. A turn that reads the same scale
        # is the gyro's; the other inertia variants remain.
        turn = turn_share(basis)
        if turn is not None:
            share, share_se = turn
            both_se = float(np.hypot(share_se, se[0]))
            if abs(share) > TURN_SCALE_SE * share_se and abs(share - beta[0]) < (
                TURN_SCALE_SE * both_se
            ):
                return (
                    f"the compass's take-off turn reads the same scale ({share:+.3f} of the "
                    "turn left), which a gyro scale shows and an inertia does not"
                )
        return ""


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
        Inertia("inertia", "", _AXES, "p", "tilt", MOMENT_HINT, "moment"),
        # Never beside another inertia variant: it is every axis of them at once.
        InertiaAll(
            "inertia",
            "all axes",
            _AXES,
            "p",
            "tilt",
            MOMENT_HINT,
            "moment",
            excluded_by=("inertia",),
        ),
        InertiaZ(
            "inertia", "z", ("iz",), "r", "throttle", YAW_HINT, "moment", shared_column=YAW_COLUMN
        ),
    ]


ANALYSIS = EffectAnalysis(
    "inertia",
    _candidates,
    _GYRO,
    "the angular response to the motors' moments: needs roll or pitch motion",
    excludes=("gyro_scale",),
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
