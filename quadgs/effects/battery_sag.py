"""The battery_sag effect: rotor speed falls as the battery discharges.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import THRUST_CHANNELS, THRUST_HINT, EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Design, thrust_columns
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_BATT_RATE_T] += e["rate_per_s"]
    m[plant.M_BATT_RATE_Q] += e["per_charge"]


DEFINITION = EffectDef(
    "battery_sag",
    "rotor speed falls as the battery discharges",
    "The motors' static curves are scaled by 1 - rate_per_s t - per_charge Q, t the time "
    "since power-on and Q the charge drawn in hover-seconds (current taken as omega^3): "
    "at a constant width the rotors turn a little slower as the flight goes on.",
    {
        "rate_per_s": param(0.0005, "1/s", 0.0, 0.01, (0.0001, 0.0008), "loss per second"),
        "per_charge": param(0.0, "1/hover-s", 0.0, 0.05, (0.0, 0.003), "loss per hover-second"),
    },
    _apply,
    neutral={"rate_per_s": 0.0, "per_charge": 0.0},
)


# ----------------------------------------------------------------- the analyzer's half
#: Largest thrust loss [fraction] a battery sag may reach by the end of a flight. Thrust
#: effects of different shapes (a ramp, a step, a height profile) are nearly collinear near
#: hover: fitted together as stand-ins for an effect the library misses, two of them can
#: run to large opposite values (a 0.4 kg lighter vehicle with a 70 % weaker pack) that fit
#: a small difference. A real pack loses a few percent in a flight of minutes.
SAG_MAX_LOSS = 0.3


@dataclass
class BatterySag(Candidate):
    """Static curves scaled by ``1 - rate t`` (time since power-on) or ``1 - rate Q``
    (charge drawn, hover-seconds with current taken as omega^3)."""

    def design(self, basis: Basis, theta: object) -> Design:
        key = ("sag", self.variant)
        if key not in basis.cache:
            thrust = basis.nominal.thrust_N
            if self.variant == "charge":
                omega0 = basis.params.hover_omega_radps
                load = np.mean((basis.nominal.omega_radps / omega0) ** 3, axis=1)
                s = np.concatenate([[0.0], np.cumsum(load[:-1]) * 1e-3]) + basis.grid_t_s[0]
            else:
                s = basis.grid_t_s
            basis.cache[key] = thrust_columns(basis, -2.0 * s[:, None] * thrust)
        return Design([basis.cache[key]])

    def parameters(self, basis, theta, beta, se, theta_se):
        name = "per_charge" if self.variant == "charge" else "rate_per_s"
        t_end = float(basis.flight.t_s[basis.flight.airborne][-1])
        return (
            {name: float(beta[0]), "_thrust_loss_at_end": float(2 * beta[0] * t_end)},
            {name: float(se[0]), "_thrust_loss_at_end": float(2 * se[0] * t_end)},
        )

    def implausible(self, basis, theta, beta, se):
        t_end = float(basis.flight.t_s[basis.flight.airborne][-1])
        if beta[0] <= 0:
            return "the thrust grows, a battery does not"
        if 2 * beta[0] * t_end < 0.01:
            return "under 1 % thrust lost by the end of the flight"
        if 2 * beta[0] * t_end > SAG_MAX_LOSS:
            return (
                f"{100 * 2 * beta[0] * t_end:.0f} % thrust lost by the end of the flight: "
                "no pack sags that far in one flight"
            )
        return ""


def _candidates() -> list[Candidate]:
    return [
        BatterySag("battery_sag", "time", ("rate_per_s",), "z", "time", THRUST_HINT, "thrust"),
        BatterySag("battery_sag", "charge", ("per_charge",), "z", "energy", THRUST_HINT, "thrust"),
    ]


ANALYSIS = EffectAnalysis(
    "battery_sag",
    _candidates,
    THRUST_CHANNELS,
    "a thrust loss growing with time (or charge drawn) in the height channel: needs "
    "a flight long enough to lose about 1 % of thrust",
    variants_exclusive=True,
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
