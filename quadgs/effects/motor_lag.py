"""The motor_lag effect: the motors' time constant differs from 0.162 s.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import LAG_HINT, THRUST_CHANNELS, EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Design, replay_offset
from quadgs.analyzer.model import Basis
from quadgs.effects.motor_gain import PairThrustYaw
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, motor_param, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    motor = int(e["motor"])
    if motor == 0:
        m[plant.M_TAU : plant.M_TAU + 4] = e["tau"]
    else:
        m[plant.M_TAU + motor - 1] = e["tau"]


DEFINITION = EffectDef(
    "motor_lag",
    "the motors' time constant differs from 0.162 s",
    "The first-order lag between a width and the rotor speed has time constant tau, for "
    "every motor or for one.",
    {
        "tau": param(0.25, "s", 1e-3, 2.0, (0.12, 0.35), "time constant"),
        "motor": motor_param(0, 0, "0 (or all) for every motor, else 1..4"),
    },
    _apply,
)


# ----------------------------------------------------------------- the analyzer's half
@dataclass
class MotorLag(Candidate):
    """The motor time constant is ``tau`` (all motors, or one)."""

    motor: int = 0

    def design(self, basis: Basis, theta: object) -> Design:
        tau = float(theta)  # type: ignore[arg-type]
        nominal = basis.params.motor.time_constant_s
        taus = [nominal] * 4
        for i in range(4):
            if self.motor in (0, i + 1):
                taus[i] = tau
        return Design([], replay_offset(basis, ("lag", self.motor, tau), tau_s=tuple(taus)))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"tau": float(theta), "motor": float(self.motor)}, {  # type: ignore[arg-type]
            "tau": float(theta_se),
            "motor": 0.0,
        }

    def implausible(self, basis, theta, beta, se):
        nominal = basis.params.motor.time_constant_s
        return "within 0.02 s of 0.162 s" if abs(float(theta) - nominal) < 0.02 else ""  # type: ignore[arg-type]

    def conflicts_with(self, accepted: Candidate) -> bool:
        # The spin pair's reading of a weak motor leaves out that motor's roll or pitch
        # moment (blade flapping cancels it at a steady speed, not in a manoeuvre): a lag on
        # one of the pair's motors is then that moment read again (multi-set flight 28:
        # motor 3 at 0.91 read as the pair, its moment as a 0.19 s lag on motor 3).
        return isinstance(accepted, PairThrustYaw) and self.motor in accepted.motors

    def sim_spec(self, params):
        return [f"motor_lag:tau={params['tau']:.6g},motor={self.motor}"]


def _candidates() -> list[Candidate]:
    every = MotorLag(
        "motor_lag",
        "all motors",
        (),
        "p",
        "throttle rate",
        LAG_HINT,
        "timing",
        grid_values=[0.06, 0.09, 0.12, 0.14, 0.185, 0.21, 0.24, 0.28, 0.33, 0.40],
        motor=0,
    )
    return [every] + [
        MotorLag(
            "motor_lag",
            f"motor {m}",
            (),
            "p",
            "throttle rate",
            LAG_HINT,
            "timing",
            grid_values=[0.08, 0.12, 0.19, 0.24, 0.32],
            motor=m,
        )
        for m in (1, 2, 3, 4)
    ]


ANALYSIS = EffectAnalysis(
    "motor_lag",
    _candidates,
    THRUST_CHANNELS,
    "a slower (or faster) rotor response: needs fast changes of the widths",
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
