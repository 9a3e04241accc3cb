"""The latency effect: delay between the firmware's command and the motors.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import LAG_HINT, THRUST_CHANNELS, EffectAnalysis, Entry, Tie
from quadgs.analyzer.effects import Candidate, Design, replay_offset
from quadgs.analyzer.experiments import timing_doublets
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, EffectError, param
from quadgs.simulator.params import VehicleParams

# ---------------------------------------------------------------- the simulator's half
LATENCY_MAX_S = 1.2


def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_LATENCY] += e["s"]
    if m[plant.M_LATENCY] > LATENCY_MAX_S:
        raise EffectError(f"effect 'latency': the total latency is over {LATENCY_MAX_S} s")


DEFINITION = EffectDef(
    "latency",
    "delay between the firmware's command and the motors",
    "The motors see each width s seconds after the firmware writes it (1 ms resolution): "
    "the real board's compass wait and the ESC's servo frame.",
    {"s": param(0.03, "s", 0.0, LATENCY_MAX_S, (0.005, 0.05), "delay")},
    _apply,
)


# ----------------------------------------------------------------- the analyzer's half
@dataclass
class Latency(Candidate):
    """The motors act ``s`` seconds after the firmware's write."""

    def design(self, basis: Basis, theta: object) -> Design:
        delay = int(theta)  # type: ignore[call-overload]
        return Design([], replay_offset(basis, ("delay", delay), delay_ms=delay))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"s": float(theta) / 1000.0}, {"s": float(theta_se) / 1000.0}  # type: ignore[arg-type]

    def implausible(self, basis, theta, beta, se):
        return "under 5 ms" if float(theta) < 5 else ""  # type: ignore[arg-type]


def _candidates() -> list[Candidate]:
    return [
        Latency(
            "latency",
            "",
            (),
            "p",
            "throttle rate",
            LAG_HINT,
            "timing",
            grid_values=[*range(2, 32, 2), *range(32, 84, 4)],
        )
    ]


ANALYSIS = EffectAnalysis(
    "latency",
    _candidates,
    THRUST_CHANNELS,
    "a delayed response to every write: needs changing commands (steps, doublets) or "
    "the controller's own activity",
    ties=(Tie("motor_lag", timing_doublets),),
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
