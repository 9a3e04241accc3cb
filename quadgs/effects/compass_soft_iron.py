"""The compass_soft_iron effect: heading error that varies with heading.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Columns, Design
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams

# ---------------------------------------------------------------- the simulator's half
_SOFT = (-10.0, 10.0)


def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_SOFT_IRON : plant.M_SOFT_IRON + 4] += np.radians([e["a"], e["b"], e["c"], e["d"]])


DEFINITION = EffectDef(
    "compass_soft_iron",
    "heading error that varies with heading",
    "The heading reads off by a sin psi + b cos psi + c sin 2psi + d cos 2psi degrees. "
    "A flight that never turns sees only its value at one heading (a constant offset).",
    {
        "a": param(3.0, "deg", -45.0, 45.0, _SOFT, "first harmonic, sine"),
        "b": param(0.0, "deg", -45.0, 45.0, _SOFT, "first harmonic, cosine"),
        "c": param(1.0, "deg", -45.0, 45.0, _SOFT, "second harmonic, sine"),
        "d": param(0.0, "deg", -45.0, 45.0, _SOFT, "second harmonic, cosine"),
    },
    _apply,
    neutral={"a": 0.0, "b": 0.0, "c": 0.0, "d": 0.0},
)


# ----------------------------------------------------------------- the analyzer's half
#: Heading span [deg] below which a heading-dependent error is not looked for.
SOFT_IRON_MIN_SPAN_DEG = 30.0


#: Heading spans [deg] from which both first-harmonic coefficients (a, b), and all four, are
#: fitted: over a shorter arc a harmonic is nearly a combination of the others and the
#: free offset (the second harmonic needs most of a full turn, which a flight without yaw
#: commands does not make).
SOFT_IRON_BOTH_FIRST_SPAN_DEG = 75.0


SOFT_IRON_FULL_SPAN_DEG = 300.0


def heading_rad(basis: Basis, name: str) -> np.ndarray:
    """The heading psi [rad] at a compass channel's samples.

    In flight the gyro's yaw placed on the EKF's prior (:func:`_flight_heading_rad`); over
    the take-off window the gyro's yaw, placed on the prior's mean over the window's
    airborne part: before take-off the estimate may still be converging from its start
    value (the v2 EKF starts at 0 and takes about half a second to reach a start facing
    away from north), while the vehicle has not moved.
    """
    ch = basis.channels[name]
    if name != "heading_turn":
        return _flight_heading_rad(basis)
    key = ("turn_heading",)
    if key not in basis.cache:
        gyro = np.radians(basis.psi_gyro_deg[ch.rows])
        air = basis.flight.airborne[ch.rows]
        diff = basis.psi_prior[ch.rows][air] - gyro[air]
        anchor = np.arctan2(np.mean(np.sin(diff)), np.mean(np.cos(diff))) if air.any() else 0.0
        basis.cache[key] = gyro + anchor
    return basis.cache[key]  # type: ignore[return-value]


def _flight_heading_rad(basis: Basis) -> np.ndarray:
    """The heading psi [rad] at the flight's heading samples, free of the compass's noise.

    The EKF's prior heading has fused every earlier compass reading, so at harmonics of it
    the compass's own error reads itself: beside a dipping field, the harmonics of the prior
    gained a chi-square of 188 at a = -28 deg on the flight's heading of standard-set flight
    1 (no compass error; the harmonics of its posterior, 1054), those of the gyro's yaw 2.
    The gyro's yaw is therefore placed on the prior by a line per heading segment (the
    channel's own free offset and drift): that follows a drifting yaw gyro and averages the
    compass noise over the segment's hundreds of samples.
    """
    key = ("flight_heading",)
    if key not in basis.cache:
        ch = basis.channels["heading"]
        gyro = np.radians(basis.psi_gyro_deg[ch.rows])
        gap = np.unwrap(basis.psi_prior[ch.rows] - gyro)
        psi = gyro.copy()
        for seg in np.unique(ch.seg):
            i = ch.seg == seg
            if i.sum() < 3:
                psi[i] += np.mean(gap[i])
                continue
            line = np.polyfit(ch.t_s[i] - ch.t_s[i][0], gap[i], 1)
            psi[i] += np.polyval(line, ch.t_s[i] - ch.t_s[i][0])
        basis.cache[key] = psi
    return basis.cache[key]  # type: ignore[return-value]


def heading_span_deg(basis: Basis) -> float:
    """Heading range [deg] the compass channels cover (2-98 %).

    The v2 LQR holds the estimated yaw at 0, so a flight spans a wide range only in the
    take-off turn of a vehicle set down facing away from north (or in a long drift).
    """
    span = 0.0
    for name in ("heading", "heading_turn"):
        ch = basis.channels.get(name)
        if ch is None or ch.n < 50:
            continue
        psi = np.degrees(np.unwrap(heading_rad(basis, name)))
        span = max(span, float(np.percentile(psi, 98) - np.percentile(psi, 2)))
    return span


@dataclass
class CompassSoftIron(Candidate):
    """Heading error a sin psi + b cos psi + c sin 2psi + d cos 2psi [deg], seen as the compass
    disagreeing with the gyro's yaw where the heading changes (the take-off turn; a
    coefficient given without an error is not resolved by the turn and set to 0)."""

    def _mixing(self, basis: Basis) -> np.ndarray:
        """``(k, 4)``: the fitted columns as combinations of the four harmonics.

        Over a full turn all four; over a take-off turn of 75 deg or more the first
        harmonic (over 90 deg from east or west, a and b are still nearly one combination:
        the turn pins a - b or a + b, and the split carries a large standard error); over a
        shorter arc the one first-harmonic shape it resolves, the leading principal
        direction of the centred sin and cos along it: the other hardly varies there beyond
        what the free offset takes.
        """
        key = ("soft_iron_mixing",)
        if key not in basis.cache:
            span = heading_span_deg(basis)
            if span >= SOFT_IRON_FULL_SPAN_DEG:
                mix = np.eye(4)
            elif span >= SOFT_IRON_BOTH_FIRST_SPAN_DEG or "heading_turn" not in basis.channels:
                mix = np.eye(4)[:2]
            else:
                psi = heading_rad(basis, "heading_turn")
                f = np.column_stack([np.sin(psi), np.cos(psi)])
                _, _, vt = np.linalg.svd(f - f.mean(axis=0), full_matrices=False)
                mix = np.zeros((1, 4))
                mix[0, :2] = vt[0] * np.sign(vt[0][np.argmax(np.abs(vt[0]))])
            basis.cache[key] = mix
        return basis.cache[key]  # type: ignore[return-value]

    def design(self, basis: Basis, theta: object) -> Design:
        mix = self._mixing(basis)
        cols: list[Columns] = [{} for _ in mix]
        for name in ("heading", "heading_turn"):
            if name not in basis.channels:
                continue
            psi = heading_rad(basis, name)
            harmonics = np.column_stack(
                [np.sin(psi), np.cos(psi), np.sin(2 * psi), np.cos(2 * psi)]
            )
            for c, m in zip(cols, mix, strict=True):
                # The reading counts the other way round (reading = -(psi + error)).
                c[name] = -np.degrees(harmonics @ m)
        rest = basis.channels.get("heading_rest")
        declared = basis.flight.set_down_heading_deg
        if rest is not None and declared is not None:
            # At rest the heading is the declared one, so the error there is the harmonics'
            # value at it: with it, a constant offset no longer stands in for soft iron.
            psi = np.radians(declared)
            at_rest = np.array([np.sin(psi), np.cos(psi), np.sin(2 * psi), np.cos(2 * psi)])
            for c, m in zip(cols, mix, strict=True):
                c["heading_rest"] = np.full(rest.n, -np.degrees(at_rest @ m))
        return Design(cols)

    def parameters(self, basis, theta, beta, se, theta_se):
        mix = self._mixing(basis)
        coef = np.degrees(beta @ mix)
        # A coefficient the flight does not resolve (outside the fitted combinations) is
        # reported as 0 with an unknown error.
        fitted = np.abs(mix).sum(axis=0) > 0
        unc = np.where(fitted, np.degrees(np.sqrt((se[:, None] ** 2 * mix**2).sum(axis=0))), np.nan)
        names = ("a", "b", "c", "d")
        return (
            {n: float(v) for n, v in zip(names, coef, strict=True)},
            {n: float(v) for n, v in zip(names, unc, strict=True)},
        )

    def implausible(self, basis, theta, beta, se):
        span = heading_span_deg(basis)
        if span < SOFT_IRON_MIN_SPAN_DEG:
            return (
                f"the heading spans only {span:.0f} deg; a heading-dependent error needs a yaw "
                "turn (a start facing away from north gives one at take-off)"
            )
        amplitude = np.degrees(np.max(np.abs(beta)))
        if amplitude > 30.0:
            return f"a {amplitude:.0f} deg amplitude is not a compass error"
        return "under 2 deg" if amplitude < 2.0 else ""


def _candidates() -> list[Candidate]:
    return [
        CompassSoftIron(
            "compass_soft_iron",
            "",
            ("a", "b", "c", "d"),
            "heading_turn",
            "heading",
            "a slow yaw turn through all headings maps a heading-dependent error",
            "compass",
        )
    ]


ANALYSIS = EffectAnalysis(
    "compass_soft_iron",
    _candidates,
    ("heading", "heading_turn"),
    "a heading error that changes with heading: needs a yaw turn of at least 30 deg (a "
    "start facing away from north gives one at take-off); from a north start without a "
    "turn it is a constant offset, compass_bias's signature",
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
