"""The mag_inclination effect: the field dips; a 2-axis compass errs when tilted.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Design, take_off_turn_deg
from quadgs.analyzer.model import Basis, compass_reading_deg
from quadgs.effects.compass_soft_iron import SOFT_IRON_MIN_SPAN_DEG, heading_rad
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
#: Fewest rows before the motors start to read the gyros' offsets from.
REST_MIN_ROWS = 25
#: Time after the lift-off [s] over which the gyro integral's drift is read against the
#: smoothed attitude: past the lift-off's transient, which the smoothed attitude spreads.
DRIFT_FIT_S = (2.0, 10.0)


def take_off_tilt_rad(basis: Basis) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch [rad] at the ``heading_turn`` channel's samples.

    The gyros' Euler rates, less their mean before the motors start, integrated from a level
    attitude at the window's first row (the vehicle stands on the floor): over the window's
    few seconds the integral is exact to the gyros' scale, and it reads no accelerometer,
    which a bias would tilt. The smoothed attitude misses the yaw rate's coupling into the
    tilt (3 deg of tilt turn 200 deg/s of yaw into 10 deg/s of roll) and spreads the
    lift-off over seconds, and the firmware's estimate lags it by its 0.4 s correction:
    beside a field dipping by 64 deg (standard-set flight 35, a take-off turn of 172 deg)
    the dip's column at either left a first harmonic of 6-9 deg that soft iron took
    (chi-square gain 145 and 129; on this tilt, 11). Not a median: the quantised gyro's
    median at rest is a whole count (about 1 deg/s), nor every standing row: the vehicle
    starts the turn on its feet as the motors spin up.

    A drifting gyro's offset ramps on after the rest, and its integral bends away by the
    ramp's square: that bend (one coefficient per axis, nil at the first row) is read
    against the smoothed attitude over :data:`DRIFT_FIT_S` after the lift-off. Without it a
    drift of 0.2 deg/s per s tilted the integral by degrees within the window, and beside a
    45 deg dip the compass's yaw drift read 0.30 for 0.6 deg/s per s (with it, 0.56).
    """
    key = ("take_off_tilt",)
    if key not in basis.cache:
        rows = basis.channels["heading_turn"].rows
        flight = basis.flight
        col = flight.col
        t = flight.t_s
        t_air = t[int(np.argmax(flight.airborne))]
        a = int(rows[0])
        b = max(int(rows[-1]) + 1, int(np.searchsorted(t, t_air + DRIFT_FIT_S[1])))
        rates = np.stack([col["p"], col["q"], col["r"]], axis=1)[a:b]
        still = np.cumsum(flight.pwm_us[a:b].max(axis=1) > 0) == 0
        if still.sum() >= REST_MIN_ROWS:
            rates = rates - rates[still].mean(axis=0)
        phi, theta = np.zeros(b - a), np.zeros(b - a)
        dt = np.diff(t[a:b])
        for k in range(1, b - a):
            # The sample at k covers the step to k.
            p, q, r = rates[k]
            f, th = phi[k - 1], theta[k - 1]
            phi[k] = f + dt[k - 1] * (p + (q * np.sin(f) + r * np.cos(f)) * np.tan(th))
            theta[k] = th + dt[k - 1] * (q * np.cos(f) - r * np.sin(f))
        bend = (t[a:b] - t[a]) ** 2
        late = t[a:b] >= t_air + DRIFT_FIT_S[0]
        if late.any():
            for est, smooth in zip((phi, theta), basis.smoothed_attitude(), strict=True):
                gap = smooth[a:b][late] - est[late]
                est += bend * float(gap @ bend[late]) / float(bend[late] @ bend[late])
        basis.cache[key] = (phi[rows - a], theta[rows - a])
    return basis.cache[key]  # type: ignore[return-value]


#: Largest RMS difference [deg] between the take-off tilt and the firmware's over the window
#: at which the turn's heading is read: the gyro's yaw there is integrated with the
#: firmware's tilt in the Euler rate, and a larger difference puts it degrees off.
TURN_TILT_AGREE_DEG = 10.0


def _turns(basis: Basis) -> bool:
    """True when the dip is read in the take-off turn too.

    From a turn of :data:`SOFT_IRON_MIN_SPAN_DEG` or more (the span from which a
    heading-dependent error is looked for there: below it a north start keeps the dip read
    on the flight's heading alone), and where the take-off tilt and the firmware's agree to
    :data:`TURN_TILT_AGREE_DEG`: on standard-set flight 16 (a lift-off that tips the vehicle
    by some 30 deg) they differ by 17 deg rms, the turn's heading is 5-10 deg off, and read
    there the dip's column left a yaw drift of -0.63 deg/s per s that the flight does not
    carry; on the other 26 flights of the set with a turn, 1.8-5.4 deg rms.
    """
    if take_off_turn_deg(basis) < SOFT_IRON_MIN_SPAN_DEG:
        return False
    turn = basis.channels["heading_turn"]
    phi, theta = take_off_tilt_rad(basis)
    col = basis.flight.col
    gap = np.hypot(phi - col["phi"][turn.rows], theta - col["theta"][turn.rows])
    return bool(np.degrees(np.sqrt(np.mean(gap**2))) <= TURN_TILT_AGREE_DEG)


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
        if _turns(basis):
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
