"""The mag_inclination effect: the field dips; a 2-axis compass errs when tilted.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Design
from quadgs.analyzer.model import Basis, compass_reading_deg
from quadgs.effects.compass_soft_iron import heading_rad
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_MAG_INCL] = math.radians(e["deg"])


DEFINITION = EffectDef(
    "mag_inclination",
    "the field dips; a 2-axis compass errs when tilted",
    "The earth's field dips deg below north; the 2-axis compass in the frame's plane reads "
    "the tilted projection, so its heading errs when the vehicle tilts.",
    {"deg": param(60.0, "deg", -90.0, 90.0, (20.0, 70.0), "inclination")},
    _apply,
)


# ----------------------------------------------------------------- the analyzer's half
#: Fewest rows at rest before the take-off to read the gyros' offsets and the floor's tilt from.
REST_MIN_ROWS = 25


def take_off_tilt_rad(basis: Basis) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch [rad] at the ``heading_turn`` channel's samples.

    The gyros' Euler rates integrated from the rest before the take-off, where the floor's
    tilt is the accelerometers' and the gyros' offsets their median: over the window's few
    seconds the integral is exact to the gyros' scale. The smoothed attitude misses the
    yaw rate's coupling into the tilt and spreads the lift-off over seconds, and the
    firmware's estimate lags it by its 0.4 s correction: beside a field dipping by 64 deg
    (standard-set flight 35, a take-off turn of 172 deg) the dip's column at either left a
    first harmonic of 6-9 deg that soft iron took (chi-square gain 145 and 129; on this
    tilt, 1).
    """
    key = ("take_off_tilt",)
    if key not in basis.cache:
        rows = basis.channels["heading_turn"].rows
        flight = basis.flight
        col = flight.col
        a, b = int(rows[0]), int(rows[-1]) + 1
        rates = np.stack([col["p"], col["q"], col["r"]], axis=1)[a:b]
        rest = ~flight.airborne[a:b]
        rest &= np.cumsum(~rest) == 0
        g = basis.params.body.gravity_mps2
        phi, theta = np.zeros(b - a), np.zeros(b - a)
        if rest.sum() >= REST_MIN_ROWS:
            # Medians: the motors' spin-up and the turn's start reach into the rest's end.
            rates = rates - np.median(rates[rest], axis=0)
            phi[0] = np.median(np.arcsin(np.clip(col["ay"][a:b][rest] / g, -0.5, 0.5)))
            theta[0] = np.median(np.arcsin(np.clip(-col["ax"][a:b][rest] / g, -0.5, 0.5)))
        dt = np.diff(flight.t_s[a:b])
        for k in range(1, b - a):
            # The sample at k covers the step to k.
            p, q, r = rates[k]
            f, th = phi[k - 1], theta[k - 1]
            phi[k] = f + dt[k - 1] * (p + (q * np.sin(f) + r * np.cos(f)) * np.tan(th))
            theta[k] = th + dt[k - 1] * (q * np.cos(f) - r * np.sin(f))
        basis.cache[key] = (phi[rows - a], theta[rows - a])
    return basis.cache[key]  # type: ignore[return-value]


@dataclass
class MagInclination(Candidate):
    """The field dips by ``deg``; a 2-axis compass in the craft's plane errs when tilted."""

    def _column(self, basis: Basis, incl_deg: float) -> np.ndarray:
        key = ("incl", round(incl_deg, 2))
        if key not in basis.cache:
            phi, theta = basis.smoothed_attitude()
            psi = basis.psi_prior
            nominal = compass_reading_deg(phi, theta, psi, 0.0)
            tilted = compass_reading_deg(phi, theta, psi, np.radians(incl_deg))
            diff = (tilted - nominal + 180.0) % 360.0 - 180.0
            basis.cache[key] = basis.at_rows("heading", diff / np.tan(np.radians(incl_deg)))
        return basis.cache[key]

    def _turn_column(self, basis: Basis, incl_deg: float) -> np.ndarray:
        """The same over the take-off window, at the turn's heading and tilt: there the
        EKF's prior heading is still converging (from 0 on the v2 firmware) or lags the
        turn by some 10 deg, and a steep field's error in the lift-off's tilt changes with
        the heading the turn sweeps."""
        key = ("incl_turn", round(incl_deg, 2))
        if key not in basis.cache:
            phi, theta = take_off_tilt_rad(basis)
            psi = heading_rad(basis, "heading_turn")
            nominal = compass_reading_deg(phi, theta, psi, 0.0)
            tilted = compass_reading_deg(phi, theta, psi, np.radians(incl_deg))
            diff = (tilted - nominal + 180.0) % 360.0 - 180.0
            basis.cache[key] = diff / np.tan(np.radians(incl_deg))
        return basis.cache[key]

    def design(self, basis: Basis, theta: object) -> Design:
        incl = 45.0 if theta is None else float(theta)  # type: ignore[arg-type]
        cols = {"heading": self._column(basis, incl)}
        if "heading_turn" in basis.channels:
            cols["heading_turn"] = self._turn_column(basis, incl)
        return Design([cols])

    def refine(self, theta, beta):
        deg = float(np.degrees(np.arctan(beta[0])))
        if abs(deg) < 5.0:
            return None
        return deg

    def parameters(self, basis, theta, beta, se, theta_se):
        deg = float(np.degrees(np.arctan(beta[0])))
        unc = float(np.degrees(se[0] / (1 + beta[0] ** 2)))
        return {"deg": deg}, {"deg": unc}

    def implausible(self, basis, theta, beta, se):
        return "under 10 deg" if abs(np.degrees(np.arctan(beta[0]))) < 10 else ""


def _candidates() -> list[Candidate]:
    return [
        MagInclination(
            "mag_inclination",
            "",
            ("tan_incl",),
            "heading",
            "tilt",
            "roll and pitch doublets tilt the compass and expose the dip",
            "compass",
        )
    ]


ANALYSIS = EffectAnalysis(
    "mag_inclination",
    _candidates,
    ("heading", "heading_turn"),
    "a heading error that follows the tilt: needs roll or pitch motion",
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
