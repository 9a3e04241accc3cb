"""The rangefinder_bias effect: range reads scaled or offset (floor material, mounting).

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry, Tie, Unmeasured
from quadgs.analyzer.effects import Candidate, Design
from quadgs.analyzer.experiments import range_steps
from quadgs.analyzer.fit import prepare_channel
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
#: Smallest reading [m] above the clipped floor value worth reporting as an offset: two
#: printed steps. The rest rows (hundreds) read their level to about 0.05 mm, and a nominal
#: vehicle's sit on the clip exactly; at five steps a 13 mm offset, 5.0 mm above the clip,
#: was refused (standard-set flight 33).
RANGE_OFFSET_MIN_M = 0.002


#: The scale candidate's label, as a tie names it.
SCALE_LABEL = "rangefinder_bias (scale)"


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

    def unrevealed_ties(self, basis: Basis) -> list[str]:
        # A reading high at rest is an offset or a scale above 1.14: the flight's height
        # changes tell them apart only when they read the scale well enough.
        return [SCALE_LABEL] if scale_se(basis) > RANGE_SCALE_SE_MAX else []

    def implausible(self, basis, theta, beta, se):
        if beta[0] < 0:
            return "below the clipped floor reading, which a range finder cannot read"
        return (
            f"under {1000 * RANGE_OFFSET_MIN_M:.0f} mm above the floor reading"
            if beta[0] < RANGE_OFFSET_MIN_M
            else ""
        )


#: Smallest range-finder scale error worth reporting (the realistic range starts at 5 %).
RANGE_SCALE_MIN = 0.02
#: Largest range-finder scale error reported (twice the realistic range's widest).
RANGE_SCALE_MAX = 0.2
#: Standard errors by which a one-coefficient fit must stand clear of none to be named: the
#: information criterion asks a chi-square gain of 25 plus ln n for its coefficient, 34-37
#: for the 10^4-10^5 rows of a flight, and the square root of that is about 6.
RANGE_SCALE_NAMED_SE = 6.0
#: Largest standard error of the scale [1] at which a flight can still read it: a 5 % error,
#: the realistic range's smallest, then stands :data:`RANGE_SCALE_NAMED_SE` standard errors
#: clear of none. At 0.01 (five) it could not pass: standard-set flight 31, read to +-0.0091,
#: fitted its 0.938 as 0.951 (chi-square gain 25, information-criterion gain 15).
RANGE_SCALE_SE_MAX = 0.05 / RANGE_SCALE_NAMED_SE


#: Height reading [m] under which a height segment does not read the scale: at take-off and
#: landing the feet may still bear on the floor, where the model predicts a fall the floor
#: stops (metres of column in a 2 s segment, against a step's centimetres).
SCALE_ABOVE_M = 0.15


def scale_column(basis: Basis) -> np.ndarray | None:
    """The scale's height column: the nominal prediction, zero in segments that come near
    the floor (None without a height channel)."""
    ch = basis.channels.get("z")
    col = basis.nominal_columns.get("z")
    if ch is None or col is None:
        return None
    key = ("range_scale",)
    if key not in basis.cache:
        z = basis.flight.col["z"][ch.rows]
        nseg = int(ch.seg.max()) + 1 if ch.n else 0
        lowest = np.full(nseg, np.inf)
        np.minimum.at(lowest, ch.seg[ch.seg >= 0], z[ch.seg >= 0])
        near_floor = (ch.seg < 0) | (lowest[np.maximum(ch.seg, 0)] < SCALE_ABOVE_M)
        basis.cache[key] = np.where(near_floor, 0.0, col)
    return basis.cache[key]  # type: ignore[return-value]


def scale_se(basis: Basis) -> float:
    """The least-squares standard error [1] of the range scale this flight's height channel
    gives (infinite without one): how much height change the flight made, against the range
    noise at the heights it made it."""
    key = ("range_scale_se",)
    if key not in basis.cache:
        ch = basis.channels.get("z")
        col = scale_column(basis)
        se = float("inf")
        if ch is not None and col is not None and ch.n > 20:
            info = float(np.sum(prepare_channel(ch).apply(col) ** 2))
            se = 1.0 / np.sqrt(info) if info > 0 else se
        basis.cache[key] = se
    return basis.cache[key]  # type: ignore[return-value]


@dataclass
class RangefinderScale(Candidate):
    """The range finder reads ``s`` times the distance, seen in flight against the thrust.

    The height channel compares the range with the double integral of the modelled vertical
    acceleration, per segment with a free start height and rate; a scale makes every height
    change within a segment ``s`` times what the thrust moved the vehicle by, so the column
    is the nominal prediction itself. A different thrust (a motor's gain, a mass) moves the
    hover's balance as well, which is most of its column; the scale leaves the hover alone.
    Height steps are what show it: a hover's excursions are millimetres.
    """

    def design(self, basis: Basis, theta: object) -> Design:
        col = scale_column(basis)
        return Design([{"z": col} if col is not None else {}])

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"s": 1.0 + float(beta[0]), "b": 0.0}, {"s": float(se[0]), "b": float("nan")}

    def implausible(self, basis, theta, beta, se):
        if abs(beta[0]) > RANGE_SCALE_MAX:
            # Seen on a multi-set flight: s = 0.66 standing in for a ground effect.
            return (
                f"a scale of {1.0 + beta[0]:.2f}: no range finder errs by "
                f"{100 * abs(beta[0]):.0f} % (the realistic range is 0.95-1.1); a thrust "
                "effect of the height is the likelier reading"
            )
        return (
            f"a scale error under {100 * RANGE_SCALE_MIN:.0f} %"
            if abs(beta[0]) < RANGE_SCALE_MIN
            else ""
        )


_RANGE_LOW_OFFSET_NOT_OBSERVABLE = (
    "an offset that reads low (it stays under the clip at rest, and in flight the free start "
    "height of each segment takes any offset); its scale is fitted on every flight but read "
    f"only where the height changes pin it to +-{RANGE_SCALE_SE_MAX:.4f} or better (a hover's "
    "do not, and a finding of an offset then says it cannot be told from a scale)"
)


#: What the scale's tie names besides it: the range finder reading true distances.
TRUE_SCALE = "a true scale (s = 1)"


def _unmeasured(basis: Basis) -> Unmeasured | None:
    """The scale, when this flight's height changes read it worse than RANGE_SCALE_SE_MAX."""
    se = scale_se(basis)
    if se <= RANGE_SCALE_SE_MAX:
        return None
    read = (
        f"this flight's height changes read the range finder's scale only to +-{se:.4f}"
        if np.isfinite(se)
        else "this flight has no height change away from the floor to read the range "
        "finder's scale from"
    )
    return Unmeasured(
        (SCALE_LABEL, TRUE_SCALE),
        f"{read} (a scale is read from +-{RANGE_SCALE_SE_MAX:.4f}): a scale error of up to "
        f"{100 * min(RANGE_SCALE_NAMED_SE * se, 1.0):.0f} % names nothing; a height sweep "
        "(range_steps) reads it",
        range_steps,
        beside_finding=False,
    )


def _candidates() -> list[Candidate]:
    return [
        RangefinderOffset(
            "rangefinder_bias",
            "offset",
            ("b",),
            "rest_z",
            "height",
            "large height steps show the range finder's scale (range_steps); the floor "
            "shows only an offset that reads high, and no flight an offset that reads low",
            "range",
        ),
        RangefinderScale(
            "rangefinder_bias",
            "scale",
            ("s",),
            "z",
            "height",
            "large height steps show a scale (each step's height change read s times what "
            "the thrust moved the vehicle by); the floor at rest shows an offset that reads "
            "high",
            "range",
        ),
    ]


ANALYSIS = EffectAnalysis(
    "rangefinder_bias",
    _candidates,
    ("rest_z", "z"),
    "the range at rest on the floor, when it reads high (the offset); the height steps' "
    "size against the thrust that made them (the scale)",
    not_observable=_RANGE_LOW_OFFSET_NOT_OBSERVABLE,
    # The offset is read at rest, the scale in flight: a strong thrust effect's gain in the
    # height channel is no floor for the offset, nor is a tie with one.
    variant_channels=(("offset", ("rest_z",)), ("scale", ("z",))),
    # The offset's tie with the scale, declared on the effect itself (two variants).
    ties=(Tie("rangefinder_bias", range_steps),),
    unmeasured=_unmeasured,
    unmeasured_when="the scale, when the flight's height changes read it worse than "
    f"+-{RANGE_SCALE_SE_MAX:.4f} (`scale_se`; a hover reads it to about +-0.05) and no scale "
    "is named: a scale error of "
    "up to six times that names nothing, and `range_steps` (a height sweep) reads it",
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
