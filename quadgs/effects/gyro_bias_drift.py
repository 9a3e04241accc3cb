"""The gyro_bias_drift effect: gyro bias drifts in flight.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Columns, Design
from quadgs.analyzer.model import GRID_S, Basis, first_order_lowpass
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams

# ---------------------------------------------------------------- the simulator's half
_DRIFT = (-1.0, 1.0)


def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_GYRO_DRIFT : plant.M_GYRO_DRIFT + 3] += np.radians([e["x"], e["y"], e["z"]])


DEFINITION = EffectDef(
    "gyro_bias_drift",
    "gyro bias drifts in flight",
    "Each gyro's bias ramps at (x, y, z) deg/s per second since power-on (chapter 9's "
    "figures), after the boot calibration removed the initial offset.",
    {
        "x": param(0.40, "deg/s/s", -5.0, 5.0, _DRIFT, "roll gyro ramp"),
        "y": param(0.40, "deg/s/s", -5.0, 5.0, _DRIFT, "pitch gyro ramp"),
        "z": param(0.93, "deg/s/s", -5.0, 5.0, _DRIFT, "yaw gyro ramp"),
    },
    _apply,
    neutral={"x": 0.0, "y": 0.0, "z": 0.0},
)


# ----------------------------------------------------------------- the analyzer's half
#: Drag rates c / m [1/s] the drift's height is read with besides none (drag time
#: constants of 1.5-12 s: the realistic drag coefficients on the 0.98 kg vehicle).
DRAG_PER_S_GRID = (0.0, 1.0 / 12.0, 1.0 / 6.0, 1.0 / 3.0, 1.0 / 1.5)


def drag_lowpass(x_grid: np.ndarray, drag_per_s: float) -> np.ndarray:
    """``x_grid`` (one row per replay step, GRID_S) low-passed with the time constant
    m / c = 1 / ``drag_per_s`` [1/s]: the tilt the drag's speed follows; zeros without drag.
    """
    if drag_per_s <= 0.0:
        return np.zeros_like(x_grid)
    return first_order_lowpass(x_grid, float(np.exp(-GRID_S * drag_per_s)))


def _split(theta: object) -> tuple[float, tuple[float, float] | None]:
    """The drag rate [1/s] and the ramps [deg/s per s] a drift's fit is linearised at:
    ``theta`` is None (no drag, no ramps yet), a grid's ``(rate,)`` or ``(rate, x, y)``.
    (A tuple, not a number: the search would refine a number's profile by a parabola and
    rebuild the term there, without the ramps it was linearised at.)"""
    if theta is None:
        return 0.0, None
    rate, *ramps = theta  # type: ignore[misc]
    return float(rate), (float(ramps[0]), float(ramps[1])) if ramps else None


def _yaw_drift_columns(basis: Basis) -> Columns:
    """The compass channels' view of a yaw gyro ramping at 1 rad/s^2 since power-on [deg].

    Against the gyro-integrated yaw the compass reads the ramp's integral, t^2 / 2: per
    segment the free offset and rate take its value and slope there, and the bend that is
    left is the same in every segment, independent of the heading.
    """
    return {
        name: np.degrees(0.5 * basis.channels[name].t_s ** 2)
        for name in ("heading", "heading_turn")
        if name in basis.channels
    }


def steady_ekf_gain(basis: Basis) -> float:
    """Steady Kalman gain [rad per m/s^2] of the firmware's roll and pitch filters (A.4)."""
    fw = basis.params.firmware
    g = basis.params.body.gravity_mps2
    q, r = fw.process_noise[0], fw.measurement_noise[0]
    p = 0.0
    for _ in range(5000):
        p2 = p + q
        k = g * p2 / (g * g * p2 + r)
        p = (1.0 - k * g) * p2
    return k


@dataclass
class GyroBiasDrift(Candidate):
    """Gyro bias ramping at (x, y) [deg/s per s] since power-on.

    In flight the level form's free start values absorb a bias, and its ramp is a slope per
    segment there, the same as a constant moment's, so the in-flight evidence is the x and y
    accelerometers': the gyro-integrated tilt drifts by the ramp's integral, held back by
    the tilt reference's pull towards the EKF prior, which itself lags by ``T b / (K g)`` (K
    its steady gain). At rest on the floor after landing the roll and pitch gyros read the
    bias gathered since the boot calibration directly. Yaw has no accelerometer view, its
    rate channel in flight is driven by noise through the controller (see yaw_torque) and a
    landed vehicle often still turns on the floor: its ramp is read from the compass, which
    the gyro-integrated yaw leaves behind by the ramp's integral, t^2 / 2.

    The roll and pitch ramps carry a height column too (:meth:`_height`): the controller
    levels the lagging estimate, so the vehicle flies tilted by the lag and lifts less than
    the nominal model, which projects the thrust with the estimate, predicts. That loss is
    second order in the ramp, so the column is linearised at the ramps of the fit before
    (:meth:`refine`); it shares their coefficients and cannot stand alone.
    """

    def _tilt_error(self, basis: Basis) -> np.ndarray:
        """The tilt reference's error per row [rad] per unit ramp [rad/s^2]."""
        if ("drift_tilt",) not in basis.cache:
            T = basis.params.firmware.period_s
            g = basis.params.body.gravity_mps2
            t = basis.flight.t_s
            gyro = np.cumsum(t) * T
            prior = T * t / (steady_ekf_gain(basis) * g)
            basis.cache[("drift_tilt",)] = gyro - basis.level_lowpass(gyro - prior)
        return basis.cache[("drift_tilt",)]  # type: ignore[return-value]

    def _lag_s(self, basis: Basis) -> np.ndarray:
        """The firmware's tilt estimate's lag [rad] per unit ramp [rad/s^2] on the grid.

        Each roll and pitch filter predicts with the gyro and corrects by its steady gain
        K, so its error e follows ``e' = (1 - K g) (e + T b t)`` per tick: behind a ramp
        it settles at ``T (1 - K g) / (K g) b (t - T / (K g))``, within 0.4 s.
        """
        kg = steady_ekf_gain(basis) * basis.params.body.gravity_mps2
        T = basis.params.firmware.period_s
        return T * (1.0 - kg) / kg * np.maximum(basis.grid_t_s - T / kg, 0.0)

    def _height(
        self, basis: Basis, ramps: tuple[float, float] | None, drag_per_s: float
    ) -> tuple[list[np.ndarray], np.ndarray]:
        """The height channel's columns per roll and pitch ramp [m per rad/s^2] and its
        offset [m], linearised at ``ramps`` [deg/s per s], with a drag rate c / m
        ``drag_per_s`` [1/s] (0: no drag).

        The controller levels the estimate, so the vehicle flies tilted by the estimate's
        lag while the nominal model projects the thrust with the estimated tilt: it lifts
        ``cos(phi - d_phi) cos(theta - d_theta)`` of the thrust, not ``cos phi cos theta``
        (about ``1 - d^2 / 2``, a loss growing as t^2). The range finder's reading is turned
        into a height with the estimated tilt as well, which reads the same factor high.
        Drag on the body's x and y axes turns that loss round: the tilt drives the vehicle
        until the drag balances the thrust's horizontal part, and the drag, along the
        tilted body, then lifts ``x sin(tilt)`` of the thrust, x the tilt low-passed with
        m / c (small angles; steady, the lift is ``1 / cos(tilt)``, a gain as t^2).
        """
        b0 = np.radians(ramps if ramps is not None else (0.0, 0.0))
        rog = basis.row_of_grid
        col = basis.flight.col
        lag = self._lag_s(basis)
        phi, tht = col["phi"][rog], col["theta"][rog]

        def low(x: np.ndarray) -> np.ndarray:
            return drag_lowpass(x, drag_per_s)

        d_phi, d_tht = phi - lag * b0[0], tht - lag * b0[1]
        x_phi, x_tht, x_lag = low(d_phi), low(d_tht), low(lag)
        # The geometric factor (the range finder's reading) and the lift's; each linearised
        # at b0 as slopes . b + rest, less the same vehicle's without the drift (the drag's
        # own lift is not the drift's).
        geom = np.cos(d_phi) * np.cos(d_tht)
        geom_slopes = (lag * np.sin(d_phi) * np.cos(d_tht), lag * np.cos(d_phi) * np.sin(d_tht))
        lift_f = geom + x_phi * np.sin(d_phi) + x_tht * np.sin(d_tht)
        lift_slopes = (
            geom_slopes[0] - x_lag * np.sin(d_phi) - lag * x_phi * np.cos(d_phi),
            geom_slopes[1] - x_lag * np.sin(d_tht) - lag * x_tht * np.cos(d_tht),
        )
        drag_lift = low(phi) * np.sin(phi) + low(tht) * np.sin(tht)
        geom_rest = geom - basis.cos_tilt_grid - geom_slopes[0] * b0[0] - geom_slopes[1] * b0[1]
        lift_rest = (
            lift_f
            - basis.cos_tilt_grid
            - drag_lift
            - lift_slopes[0] * b0[0]
            - lift_slopes[1] * b0[1]
        )
        lift = basis.nominal.thrust_N.sum(axis=1) / basis.params.body.mass_kg
        rows = basis.channels["z"].rows
        reading = col["z"][rows]

        def column(lift_factor: np.ndarray, geom_factor: np.ndarray) -> np.ndarray:
            lifted_m = basis.dynamic_columns({"z": lift * lift_factor})["z"]
            return lifted_m - reading * geom_factor[basis.tick[rows]]

        cols = [column(ls, gs) for ls, gs in zip(lift_slopes, geom_slopes, strict=True)]
        return cols, column(lift_rest, geom_rest)

    def design(self, basis: Basis, theta: object) -> Design:
        g = basis.params.body.gravity_mps2
        err = self._tilt_error(basis)
        drag_per_s, ramps = _split(theta)
        height = self._height(basis, ramps, drag_per_s) if "z" in basis.channels else None
        cols = []
        for i, (axis, acc, sign) in enumerate((("p", "ay", -g), ("q", "ax", g))):
            c: Columns = {}
            rest = f"rest_{axis}"
            if rest in basis.channels:
                # The landed gyro reads the bias itself; the in-flight view is a
                # linearisation that a large drift (tens of degrees of tilt error) breaks.
                c[rest] = basis.channels[rest].t_s
            elif acc in basis.channels:
                c[acc] = sign * basis.at_rows(acc, err)
            if height is not None:
                c["z"] = height[0][i]
            cols.append(c)
        cols.append(_yaw_drift_columns(basis))
        offset = {"z": height[1]} if height is not None and ramps is not None else None
        return Design(cols, offset)

    def refine(self, theta, beta):
        ramps = tuple(round(float(np.degrees(b)), 4) for b in beta[:2])
        if max(abs(r) for r in ramps) < 0.01:
            return None
        return (_split(theta)[0], *ramps)

    def extra_dof(self, theta):
        # The drag rate is a parameter the fit chose.
        return 1 if _split(theta)[0] > 0.0 else 0

    def parameters(self, basis, theta, beta, se, theta_se):
        names = ("x", "y", "z")
        out = {n: float(np.degrees(b)) for n, b in zip(names, beta, strict=True)}
        unc = {n: float(np.degrees(s)) for n, s in zip(names, se, strict=True)}
        return out, unc

    def implausible(self, basis, theta, beta, se):
        return "under 0.01 deg/s per s" if np.degrees(np.max(np.abs(beta))) < 0.01 else ""


def _candidates() -> list[Candidate]:
    return [
        GyroBiasDrift(
            "gyro_bias_drift",
            "",
            ("x", "y", "z"),
            "rest_p",
            "time",
            "rest on the floor before and after the flight pins a gyro drift",
            "gyro",
            grid_values=[(rate,) for rate in DRAG_PER_S_GRID],
        )
    ]


ANALYSIS = EffectAnalysis(
    "gyro_bias_drift",
    _candidates,
    ("ax", "ay", "rest_p", "rest_q", "z", "heading", "heading_turn"),
    "the landed gyros' reading after the flight, or the tilt drift the accelerometers "
    "see in flight; the yaw axis from the compass, which the gyro-integrated yaw leaves "
    "behind by the ramp's integral; the height loses the lift of the tilt the firmware's "
    "estimate lags by",
    # The floor of a later effect is 1 % of an accepted one's whole gain on shared
    # channels, and this gain is mostly the landed gyros' (a drift of 0.2 deg/s per s
    # gains ~10^4 there, its bend in the heading a few hundred), which would bar a
    # field's dip from the compass.
    minor_channels=("heading", "heading_turn"),
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
