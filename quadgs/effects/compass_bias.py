"""The compass_bias effect: constant (hard-iron) heading offset.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry, Tie, Unmeasured
from quadgs.analyzer.effects import Candidate, Design
from quadgs.analyzer.experiments import north_set_down, take_off_turn
from quadgs.analyzer.model import Basis
from quadgs.effects.compass_soft_iron import SOFT_IRON_MIN_SPAN_DEG, heading_span_deg
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_COMPASS_BIAS] += math.radians(e["deg"])


DEFINITION = EffectDef(
    "compass_bias",
    "constant (hard-iron) heading offset",
    "The heading reads deg degrees off at every heading.",
    {"deg": param(5.0, "deg", -180.0, 180.0, (-10.0, 10.0), "offset")},
    _apply,
)


# ----------------------------------------------------------------- the analyzer's half
#: Offsets [deg] of the heading at rest from north worth reporting: below, the whole-degree
#: reading (0.45 deg off whether truncated, as modelled, or rounded) and the gyro's walk on
#: the ground (no-effect flights scatter by about 0.4 deg); above, a vehicle set down facing
#: away from north is the likelier reading.
COMPASS_BIAS_RANGE_DEG = (2.0, 30.0)


@dataclass
class CompassBias(Candidate):
    """A constant (hard-iron) heading offset [deg], read from the heading at rest before
    take-off, taking the vehicle to have been set down facing north (a simulator's zero
    state) unless the pilot declares another heading (``--set-down-heading``). A soft-iron
    error's value at that heading matches it as well."""

    def design(self, basis: Basis, theta: object) -> Design:
        ch = basis.channels.get("heading_rest")
        if ch is None:
            return Design([{}])
        # reading = -(psi + offset); the gyro's yaw since power-on is already added back.
        return Design([{"heading_rest": -np.ones(ch.n)}])

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"deg": float(beta[0])}, {"deg": float(se[0])}

    def implausible(self, basis, theta, beta, se):
        low, high = COMPASS_BIAS_RANGE_DEG
        size = abs(float(beta[0]))
        if size > high:
            return (
                f"the vehicle rested {size:.0f} deg from its set-down heading: more likely set "
                "down facing that way than a compass offset (declare the heading with "
                "--set-down-heading)"
            )
        return f"under {low} deg" if size < low else ""


def _no_turn(basis: Basis) -> bool:
    """The flight's heading spans too little for a heading-dependent compass error."""
    return heading_span_deg(basis) < SOFT_IRON_MIN_SPAN_DEG


#: What the tie with the set-down heading names besides the offset.
SET_DOWN_HEADING = "the set-down heading"


def rest_heading_deg(basis: Basis) -> float | None:
    """The heading [deg from north, as ``quadgs simulate --heading``] the compass reads at
    rest before take-off, against the declared set-down heading if any (None without the
    rest rows): the compass offset on a north start, minus the offset's sign convention."""
    ch = basis.channels.get("heading_rest")
    return None if ch is None else -float(np.mean(ch.y))


def _unmeasured(basis: Basis) -> Unmeasured | None:
    """The offset against the set-down heading, when the pilot declared none.

    Without a declared heading the rest heading is one equation in two unknowns: every
    reading from 2 deg on is stated (under, it is the truncation and the gyro's walk). Up to
    30 deg the finding reads it as an offset on a north start and says so; beyond, the
    offset is refused and the tie is all the flight says of it.
    """
    heading = rest_heading_deg(basis)
    if basis.flight.set_down_heading_deg is not None or heading is None:
        return None
    if abs(heading) < COMPASS_BIAS_RANGE_DEG[0]:
        return None
    return Unmeasured(
        ("compass_bias", SET_DOWN_HEADING),
        f"the compass reads {heading:.0f} deg at rest before take-off: a vehicle set down at "
        f"{heading:.0f} deg with a true compass, or at {heading:.0f} - b deg with an offset b, "
        "reads so; set it down facing north (or declare its heading with --set-down-heading) "
        "to read the offset",
        north_set_down,
    )


def _candidates() -> list[Candidate]:
    return [
        CompassBias(
            "compass_bias",
            "",
            ("deg",),
            "heading_rest",
            "heading",
            "a yaw turn (a take-off from a start facing away from north) separates a constant "
            "offset from a soft-iron error, which changes with heading; a known start heading "
            "separates it from a vehicle set down facing away from north",
            "compass",
        )
    ]


ANALYSIS = EffectAnalysis(
    "compass_bias",
    _candidates,
    ("heading_rest",),
    "the heading at rest before take-off, against north or the heading the pilot declares "
    "with quadgs analyze --set-down-heading",
    ties=(Tie("compass_soft_iron", take_off_turn, _no_turn),),
    unmeasured=_unmeasured,
    unmeasured_when="when no set-down heading is declared and the compass reads "
    f"{COMPASS_BIAS_RANGE_DEG[0]:g} deg or more from north at rest: the offset and the "
    f"set-down heading are one unknown (up to {COMPASS_BIAS_RANGE_DEG[1]:g} deg "
    "a compass_bias finding reads the offset on an assumed north set-down and says so; "
    "beyond, no finding reads it), and `north_set_down` (a hover after a set-down facing "
    "north, or a declared heading) reads it",
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
