"""The rangefinder_bias effect: range reads scaled or offset (floor material, mounting).

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Design
from quadgs.analyzer.model import Basis, rest_range_reading_m
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_RANGE_SCALE] *= e["s"]
    m[plant.M_RANGE_BIAS] += e["b"]


DEFINITION = EffectDef(
    "rangefinder_bias",
    "range reads scaled or offset (floor material, mounting)",
    "The range finder reads s d + b for a distance d.",
    {
        "s": param(1.05, "", 0.5, 2.0, (0.95, 1.1), "scale"),
        "b": param(0.0, "m", -0.5, 0.5, (-0.03, 0.05), "offset"),
    },
    _apply,
    neutral={"s": 1.0, "b": 0.0},
)


# ----------------------------------------------------------------- the analyzer's half
#: Smallest range-finder offset [m] worth reporting (five times the printed resolution).
RANGE_OFFSET_MIN_M = 0.005


@dataclass
class RangefinderOffset(Candidate):
    """The range finder reads ``b`` [m] high, seen at rest on the floor.

    At rest the nominal count is clipped at the ADC's top (0.066 m read for the 0.058 m rest
    distance), so a reading above the clipped value is the rest distance plus an offset (or
    a scale above 1.14: one equation, reported as the offset at s = 1). The first 8 mm of an
    offset, and any offset that reads low, stay under the clip; in flight an offset is
    absorbed by the free start heights.
    """

    def design(self, basis: Basis, theta: object) -> Design:
        ch = basis.channels.get("rest_z")
        return Design([{"rest_z": np.ones(ch.n)} if ch is not None else {}])

    def _hidden_m(self, basis: Basis) -> float:
        # The part of an offset under the clip: clipped reading minus the true rest distance.
        return rest_range_reading_m(basis.params) - basis.params.rest_height_m

    def parameters(self, basis, theta, beta, se, theta_se):
        b = float(beta[0]) + self._hidden_m(basis)
        return {"s": 1.0, "b": b}, {"s": float("nan"), "b": float(se[0])}

    def implausible(self, basis, theta, beta, se):
        if beta[0] < 0:
            return "below the clipped floor reading, which a range finder cannot read"
        return (
            f"under {1000 * RANGE_OFFSET_MIN_M:.0f} mm above the floor reading"
            if beta[0] < RANGE_OFFSET_MIN_M
            else ""
        )


_RANGE_SCALE_NOT_OBSERVABLE = (
    "its scale s (its offset is tested at rest, where a reading high lifts the count off "
    "its clip): s shows only as the height channel's response against the modelled "
    "vertical acceleration, and the per-segment start height and rate absorb most of a "
    "height step: per flight s is known to about +-0.025 by least squares (whose t "
    "statistic spreads 1.6 times too wide on no-effect flights) and +-0.04 with "
    "instruments (biased by residual structure that even the setpoint alone picks up), "
    "too little for the few per cent a range finder errs by; an offset that reads low "
    "stays under the clip at rest and is absorbed by the free start heights in flight"
)


def _candidates() -> list[Candidate]:
    return [
        RangefinderOffset(
            "rangefinder_bias",
            "offset",
            ("b",),
            "rest_z",
            "height",
            "a hover at a height measured by other means would show the range finder's scale "
            "and an offset that reads low; the floor shows only an offset that reads high",
            "range",
        )
    ]


ANALYSIS = EffectAnalysis(
    "rangefinder_bias",
    _candidates,
    ("rest_z",),
    "the range at rest on the floor, when it reads high",
    not_observable=_RANGE_SCALE_NOT_OBSERVABLE,
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
