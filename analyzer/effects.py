"""The candidate library: one small class per effect id of MODEL.md's last table.

A candidate builds its regressors from the flight (raw columns per channel, before the fixed
steps of :mod:`analyzer.fit`), names its parameters with units, states the physically right
sign and the smallest size worth reporting, and says which manoeuvre would separate it from
the candidates it resembles. Nonlinear parameters (a delay, a time constant, a change time,
an inclination) are profiled over a grid (``grid``) or refined by fixed-point iteration of a
linearised column (``refine``).

The columns follow physics, not the simulator's code: battery sag is offered as a ramp in
time and as a ramp in charge drawn; ground effect is Cheeseman-Bennett's shape with a free
strength, so a different strength or a somewhat different shape still projects on it, and
what it leaves is caught by the residual tests.

Effects that this telemetry cannot see are not offered, and the report says so:
``compass_bias`` (a constant heading offset needs a reference heading) and ``drag`` (it acts
on the horizontal velocity, which no recorded channel measures). ``blade_flapping`` acts
through that velocity too, but as a moment: the gyros carry the velocity's fast changes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline

from analyzer.flight import runs
from analyzer.model import Basis

Columns = dict[str, np.ndarray]

#: Effects whose signature no recorded channel carries (see the module docstring).
NOT_OBSERVABLE: dict[str, str] = {
    "compass_bias": "a constant heading offset: the recording has no reference heading",
    "yaw_torque": (
        "with no yaw command the yaw rate is driven by sensor noise through the controller, "
        "so a yaw-response scale fitted by least squares is biased (the same holds for the "
        "z axis of gyro_scale and inertia); it needs yaw manoeuvres or instruments"
    ),
    "rangefinder_bias": (
        "the range scale shows only against height changes, which in closed loop are mostly "
        "driven by the range noise itself (biased least squares); a constant offset needs a "
        "known height"
    ),
    "drag": "acts on the horizontal velocity, which the telemetry does not measure",
}


@dataclass
class Design:
    """A candidate's regressors at one value of its nonlinear parameter.

    ``linear``: one raw column set per free coefficient; ``offset``: a fixed part (the
    difference between the nominal prediction and the prediction with the parameter),
    subtracted with coefficient 1.
    """

    linear: list[Columns]
    offset: Columns | None = None
    #: How many leading ``linear`` columns are the effect's coefficients (the robust Wald
    #: test covers only these); the rest are nuisance fitted alongside. None: all.
    tested: int | None = None


@dataclass
class Candidate:
    """Base of the library: an effect id, a variant, its free coefficients' names."""

    effect: str
    variant: str = ""
    coef_names: tuple[str, ...] = ()
    channel: str = "z"
    variable: str = "time"
    hint: str = ""
    family: str = ""
    grid_values: Sequence[object] = field(default_factory=lambda: [None])

    @property
    def label(self) -> str:
        """``effect`` or ``effect (variant)``."""
        return f"{self.effect} ({self.variant})" if self.variant else self.effect

    def grid(self, basis: Basis) -> Sequence[object]:
        """Values of the nonlinear parameter to profile over (``[None]``: none)."""
        return self.grid_values

    def design(self, basis: Basis, theta: object) -> Design:
        """The regressors at ``theta``."""
        raise NotImplementedError

    def refine(self, theta: object, beta: np.ndarray) -> object | None:
        """A better linearisation point from a fit, or None when there is nothing to refine."""
        return None

    def parameters(
        self, basis: Basis, theta: object, beta: np.ndarray, se: np.ndarray, theta_se: float
    ) -> tuple[dict[str, float], dict[str, float]]:
        """Physical parameters and their standard errors."""
        raise NotImplementedError

    def implausible(self, basis: Basis, theta: object, beta: np.ndarray, se: np.ndarray) -> str:
        """Why the fit is not physical or too small to report ('' if it is fine)."""
        return ""

    def sim_spec(self, params: dict[str, float]) -> list[str]:
        """The simulator's effect specs for a corrected replay."""
        keys = [k for k in params if not k.startswith("_")]
        return [self.effect + ":" + ",".join(f"{k}={params[k]:.6g}" for k in keys)]


def _rotor_layout(basis: Basis) -> np.ndarray:
    d = basis.params.body.arm_m
    return np.array([[d, 0.0], [0.0, -d], [-d, 0.0], [0.0, d]])


def thrust_columns(basis: Basis, d_thrust_N: np.ndarray) -> Columns:
    """Height and gyro columns of a thrust perturbation ``(G, 4)`` [N]."""
    return basis.dynamic_columns(basis.accelerations(d_thrust_N))


# ------------------------------------------------------------------------ thrust effects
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
        return ""


@dataclass
class GroundEffect(Candidate):
    """Thrust x 1 / (1 - k (R / 4 z_r)^2), z_r each rotor's height (Cheeseman-Bennett)."""

    def _gain_columns(self, basis: Basis, k0: float) -> Columns:
        key = ("ground", round(k0, 3))
        if key not in basis.cache:
            f = basis.flight
            col = f.col
            h_row = col["z"] * np.cos(col["phi"]) * np.cos(col["theta"])
            rog = basis.row_of_grid
            # Height between range reads by interpolation: in a fast take-off the held
            # reading lags by up to 40 ms, centimetres where the gain changes fastest. Only
            # the last 40 ms before a sample see that sample's reading, a negligible weight
            # in the double integral the column enters.
            upd = np.flatnonzero(f.range_update)
            h = np.interp(basis.grid_t_s, f.t_s[upd], h_row[upd])
            phi_s, theta_s = basis.smoothed_attitude()
            phi, theta = phi_s[rog], theta_s[rog]
            radius = basis.params.rotor.radius_m
            layout = _rotor_layout(basis)
            d_thrust = np.zeros_like(basis.nominal.thrust_N)
            for i, (x, y) in enumerate(layout):
                h_i = np.maximum(h + np.sin(theta) * x - np.cos(theta) * np.sin(phi) * y, 0.03)
                c = (radius / (4.0 * h_i)) ** 2
                c = np.where(h > 0.7, 0.0, c)
                lin = c / np.maximum(1.0 - k0 * c, 0.2)
                d_thrust[:, i] = basis.nominal.thrust_N[:, i] * lin
            # Height channel only: the gain's moment (the lower rotor lifts more) hangs on
            # the tilt estimate's error at the rotors' 0.29 m arm, and in the strong gyro
            # channels that error would set the fitted strength.
            basis.cache[key] = {"z": thrust_columns(basis, d_thrust)["z"]}
        return basis.cache[key]

    def design(self, basis: Basis, theta: object) -> Design:
        k0 = 1.0 if theta is None else float(theta)  # type: ignore[arg-type]
        return Design([self._gain_columns(basis, k0)])

    def refine(self, theta, beta):
        return float(np.clip(beta[0], 0.0, 6.0))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"k": float(beta[0])}, {"k": float(se[0])}

    def implausible(self, basis, theta, beta, se):
        if beta[0] <= 0:
            return "less thrust near the floor, not more"
        if beta[0] < 0.25:
            return "k under 0.25"
        return ""


@dataclass
class MotorGain(Candidate):
    """One motor's static curve x scale (its thrust x scale^2)."""

    motor: int = 1

    def design(self, basis: Basis, theta: object) -> Design:
        # Thrust x scale^2: (s^2 - 1) = (s + 1)(s - 1), linear in s - 1 at a fixed s + 1,
        # exact once the refinement has converged.
        s0 = 1.0 if theta is None else float(theta)  # type: ignore[arg-type]
        key = ("gain", self.motor, round(s0, 4))
        if key not in basis.cache:
            d_thrust = np.zeros_like(basis.nominal.thrust_N)
            d_thrust[:, self.motor - 1] = (s0 + 1.0) * basis.nominal.thrust_N[:, self.motor - 1]
            basis.cache[key] = thrust_columns(basis, d_thrust)
        return Design([basis.cache[key]])

    def refine(self, theta, beta):
        return float(np.clip(1.0 + beta[0], 0.5, 1.5))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"motor": float(self.motor), "scale": float(1 + beta[0])}, {
            "motor": 0.0,
            "scale": float(se[0]),
        }

    def implausible(self, basis, theta, beta, se):
        return "under 1 %" if abs(beta[0]) < 0.01 else ""

    def sim_spec(self, params):
        return [f"motor_gain:motor={self.motor},scale={params['scale']:.6g}"]


@dataclass
class Mass(Candidate):
    """The mass differs by delta_kg, from the start or from a change time (a payload)."""

    def grid(self, basis: Basis) -> Sequence[object]:
        t_air = basis.flight.t_s[basis.flight.airborne]
        # Not within 10 s of the take-off, where a step would mimic ground effect.
        times = np.arange(t_air[0] + 10.0, t_air[-1] - 5.0, 5.0)
        return [None, *[float(t) for t in times]]

    def design(self, basis: Basis, theta: object) -> Design:
        key = ("mass", theta)
        if key not in basis.cache:
            m = basis.params.body.mass_kg
            acc = basis.accelerations(basis.nominal.thrust_N)
            f = -acc["z"] / m
            if theta is not None:
                f = np.where(basis.grid_t_s >= float(theta), f, 0.0)  # type: ignore[arg-type]
            basis.cache[key] = basis.dynamic_columns({"z": f})
        return Design([basis.cache[key]])

    def parameters(self, basis, theta, beta, se, theta_se):
        out = {"delta_kg": float(beta[0])}
        unc = {"delta_kg": float(se[0])}
        if theta is not None:
            out["_change_time_s"] = float(theta)  # type: ignore[arg-type]
            unc["_change_time_s"] = float(theta_se)
        return out, unc

    def implausible(self, basis, theta, beta, se):
        return "under 10 g" if abs(beta[0]) < 0.010 else ""

    def sim_spec(self, params):
        return [f"mass:delta_kg={params['delta_kg']:.6g}"]


@dataclass
class Latency(Candidate):
    """The motors act ``s`` seconds after the firmware's write."""

    def design(self, basis: Basis, theta: object) -> Design:
        delay = int(theta)  # type: ignore[call-overload]
        return Design([], _replay_offset(basis, ("delay", delay), delay_ms=delay))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"s": float(theta) / 1000.0}, {"s": float(theta_se) / 1000.0}  # type: ignore[arg-type]

    def implausible(self, basis, theta, beta, se):
        return "under 5 ms" if float(theta) < 5 else ""  # type: ignore[arg-type]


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
        return Design([], _replay_offset(basis, ("lag", self.motor, tau), tau_s=tuple(taus)))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"tau": float(theta), "motor": float(self.motor)}, {  # type: ignore[arg-type]
            "tau": float(theta_se),
            "motor": 0.0,
        }

    def implausible(self, basis, theta, beta, se):
        nominal = basis.params.motor.time_constant_s
        return "within 0.02 s of 0.162 s" if abs(float(theta) - nominal) < 0.02 else ""  # type: ignore[arg-type]

    def sim_spec(self, params):
        return [f"motor_lag:tau={params['tau']:.6g},motor={self.motor}"]


def _replay_offset(basis: Basis, key: tuple, **kwargs: object) -> Columns:
    if key not in basis.cache:
        replay = basis.replay(**kwargs)  # type: ignore[arg-type]
        alt = basis.dynamic_columns(basis.nominal_accelerations(replay))
        nominal = basis.nominal_columns
        basis.cache[key] = {name: alt[name] - nominal[name] for name in alt}
    return basis.cache[key]


# -------------------------------------------------------------------- moment effects
def _rate_column(basis: Basis, axis: str, thrust_only: bool = False) -> np.ndarray:
    key = ("rate", axis, thrust_only)
    if key not in basis.cache:
        if thrust_only:
            acc = basis.accelerations(basis.nominal.thrust_N)
        else:
            acc = basis.nominal_accelerations()
        basis.cache[key] = basis.dynamic_columns({axis: acc[axis]})[axis]
    return basis.cache[key]


@dataclass
class GyroScale(Candidate):
    """Measured rate = scale x rate, per axis."""

    def design(self, basis: Basis, theta: object) -> Design:
        return Design([{a: _rate_column(basis, a)} for a in ("p", "q")])

    def parameters(self, basis, theta, beta, se, theta_se):
        names = ("x", "y")
        out = {n: float(1 + b) for n, b in zip(names, beta, strict=True)}
        unc = {n: float(s) for n, s in zip(names, se, strict=True)}
        out["z"], unc["z"] = 1.0, float("nan")
        return out, unc

    def implausible(self, basis, theta, beta, se):
        if np.max(np.abs(beta)) > 0.25:
            return "a scale error over 25 % is not a gyro's"
        return "every axis within 2 %" if np.max(np.abs(beta)) < 0.02 else ""


@dataclass
class Inertia(Candidate):
    """Ix, Iy, Iz differ (the angular response to a moment scales by I_nominal / I)."""

    def design(self, basis: Basis, theta: object) -> Design:
        return Design([{a: _rate_column(basis, a)} for a in ("p", "q")])

    def parameters(self, basis, theta, beta, se, theta_se):
        nominal = basis.params.body.inertia_kgm2
        out, unc = {}, {}
        for name, i0, b, s in zip(("ix", "iy"), nominal[:2], beta, se, strict=True):
            out[name] = float(i0 / (1 + b))
            unc[name] = float(i0 * s / (1 + b) ** 2)
        out["iz"], unc["iz"] = float(nominal[2]), float("nan")
        return out, unc

    def implausible(self, basis, theta, beta, se):
        if np.min(beta) < -0.5 or np.max(beta) > 1.0:
            return "an inertia off by more than a factor 2"
        return "every axis within 2 %" if np.max(np.abs(beta)) < 0.02 else ""


@dataclass
class ComOffset(Candidate):
    """The centre of mass sits (x, y) from the frame's centre: the thrust's lever changes."""

    def design(self, basis: Basis, theta: object) -> Design:
        if ("com",) not in basis.cache:
            ix, iy, _ = basis.params.body.inertia_kgm2
            total = basis.nominal.thrust_N.sum(axis=1)
            x_col = basis.dynamic_columns({"q": -total / iy})
            y_col = basis.dynamic_columns({"p": total / ix})
            basis.cache[("com",)] = [x_col, y_col]
        return Design(list(basis.cache[("com",)]))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"x": float(beta[0]), "y": float(beta[1])}, {"x": float(se[0]), "y": float(se[1])}

    def implausible(self, basis, theta, beta, se):
        return "under 2 mm" if np.hypot(beta[0], beta[1]) < 0.002 else ""


#: Knot spacing [s] of the smooth velocity correction fitted alongside blade_flapping: fine
#: enough for the gyro-integrated velocity's drift (periods of tens of seconds), coarse
#: enough to leave a doublet's speed changes (periods of a few seconds) to k_f.
FLAP_KNOT_S = 4.0


@dataclass
class BladeFlapping(Candidate):
    """Each rotor disc tilts away from the air it meets: a roll and pitch moment
    ``k_f sum(omega_i) (-v, u)`` against the horizontal body velocity (u, v).

    No channel measures that velocity, but with the gravity-reading accelerometer (eq 4.13)
    it is g times the tilt integrated, turned with the heading. That reconstruction drifts
    slowly (the tilt estimate's low-frequency error, which in closed loop is also what
    drives the vehicle's own slow drift): in the moment the drift is a smooth function of
    time times sum(omega), so cubic B-splines in time (knots every :data:`FLAP_KNOT_S`)
    times sum(omega) are fitted alongside on each axis as untested nuisance. k_f then rests
    on the fast speed changes (doublets, gusts of tilt), and a constant or slowly varying
    moment (a centre-of-mass offset, a motor gain, a gyro drift), which the nuisance
    absorbs, cannot pass for it.
    """

    def design(self, basis: Basis, theta: object) -> Design:
        key = ("flap",)
        if key not in basis.cache:
            ix, iy, _ = basis.params.body.inertia_kgm2
            sum_omega = basis.nominal.omega_radps.sum(axis=1)
            u, v = _horizontal_velocity(basis)
            rog = basis.row_of_grid
            cols: list[Columns] = [
                basis.dynamic_columns({"p": -sum_omega * v[rog] / ix, "q": sum_omega * u[rog] / iy})
            ]
            t_air = basis.flight.t_s[basis.flight.airborne]
            for spline in _cubic_splines(basis.grid_t_s, t_air[0], t_air[-1], FLAP_KNOT_S):
                cols.append(basis.dynamic_columns({"p": -sum_omega * spline / ix}))
                cols.append(basis.dynamic_columns({"q": sum_omega * spline / iy}))
            basis.cache[key] = cols
        return Design(list(basis.cache[key]), tested=1)  # type: ignore[arg-type]

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"k_f": float(beta[0])}, {"k_f": float(se[0])}

    def implausible(self, basis, theta, beta, se):
        if beta[0] <= 0:
            return "the moment pushes along the velocity; a rotor disc tilts away from it"
        return "k_f under 1e-6 N m per (rad/s)(m/s)" if beta[0] < 1e-6 else ""


def _horizontal_velocity(basis: Basis) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal body velocity (u, v) [m/s] per row, from the tilt alone.

    ``d(u + i v)/dt = g (n_x + i n_y) - i r (u + i v)`` with ``n`` the gravity direction in
    body axes from :meth:`Basis.smoothed_attitude` (the gyros over short spans, so the
    accelerometer noise stays out); row k's value integrates rows before k only. Zero at
    take-off (the vehicle leaves the floor at rest) and off the air.
    """
    col = basis.flight.col
    g = basis.params.body.gravity_mps2
    T = basis.params.firmware.period_s
    phi, theta = basis.smoothed_attitude()
    accel = g * (-np.sin(theta) + 1j * np.cos(theta) * np.sin(phi))
    vel = np.zeros(basis.flight.n, dtype=complex)
    for start, stop in runs(basis.flight.airborne):
        # In a frame turned by the yaw angle so far the velocity is a plain sum:
        # w_k e^{i yaw_k} = sum over j < k of T a_j e^{i yaw_(j+1)}.
        yaw = np.concatenate([[0.0], np.cumsum(col["r"][start : stop - 1]) * T])
        turned = T * accel[start : stop - 1] * np.exp(1j * yaw[1:])
        vel[start + 1 : stop] = np.cumsum(turned) * np.exp(-1j * yaw[1:])
    return vel.real, vel.imag


def _cubic_splines(t_s: np.ndarray, t0_s: float, t1_s: float, spacing_s: float) -> np.ndarray:
    """Cubic B-splines with uniform knots at most ``spacing_s`` apart spanning [t0, t1],
    evaluated at ``t_s`` (zero outside): ``(count, len(t_s))``."""
    pieces = max(1, int(np.ceil((t1_s - t0_s) / spacing_s)))
    h = (t1_s - t0_s) / pieces
    knots = t0_s + h * np.arange(-3, pieces + 4)
    inside = (t_s >= t0_s) & (t_s <= t1_s)
    out = np.zeros((pieces + 3, len(t_s)))
    dm = BSpline.design_matrix(t_s[inside], knots, 3).toarray()
    out[:, inside] = dm.T
    return out


# ---------------------------------------------------------------------- sensor effects
@dataclass
class GyroBiasDrift(Candidate):
    """Gyro bias ramping at (x, y, z) [deg/s per s] since power-on.

    In flight the level form's free start values absorb a bias, and its ramp is a slope per
    segment there, the same as a constant moment's (and far smaller than what a drifting,
    tilted flight leaves in those channels), so on roll and pitch the evidence is the
    attitude estimator's: its gyro-integrated prediction drifts from the accelerometer's
    tilt, and in steady state its innovation (the accelerometer residual against the prior
    attitude) has mean ``-T b / K`` on roll and ``+T b / |K|`` on pitch, K its steady gain.
    At rest on the floor after landing the roll and pitch gyros read the bias gathered since
    the boot calibration directly. Yaw is not estimated (reported as 0): it has no
    accelerometer view, its rate channel in flight is driven by noise through the
    controller (see yaw_torque) and a landed vehicle often still turns on the floor.
    """

    def design(self, basis: Basis, theta: object) -> Design:
        T = basis.params.firmware.period_s
        gain = steady_ekf_gain(basis)
        cols = []
        for axis, acc, sign in (("p", "ay", -1.0), ("q", "ax", 1.0)):
            c: Columns = {}
            if acc in basis.channels:
                c[acc] = sign * T / gain * basis.channels[acc].t_s
            rest = f"rest_{axis}"
            if rest in basis.channels:
                c[rest] = basis.channels[rest].t_s
            cols.append(c)
        return Design(cols)

    def parameters(self, basis, theta, beta, se, theta_se):
        names = ("x", "y")
        out = {n: float(np.degrees(b)) for n, b in zip(names, beta, strict=True)}
        unc = {n: float(np.degrees(s)) for n, s in zip(names, se, strict=True)}
        out["z"], unc["z"] = 0.0, float("nan")
        return out, unc

    def implausible(self, basis, theta, beta, se):
        return "under 0.01 deg/s per s" if np.degrees(np.max(np.abs(beta))) < 0.01 else ""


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
class AccelBias(Candidate):
    """Accelerometer bias (x, y, z) [m/s^2] after calibration: seen at rest on the floor,
    and in flight on z (x and y in flight are absorbed by the attitude estimate)."""

    def design(self, basis: Basis, theta: object) -> Design:
        cols: list[Columns] = []
        for axis in ("ax", "ay", "az"):
            c: Columns = {}
            rest = f"rest_{axis}"
            if rest in basis.channels:
                c[rest] = np.ones(basis.channels[rest].n)
            if axis == "az":
                c["az"] = np.ones(basis.channels["az"].n)
            cols.append(c)
        return Design(cols)

    def parameters(self, basis, theta, beta, se, theta_se):
        names = ("x", "y", "z")
        return (
            {n: float(b) for n, b in zip(names, beta, strict=True)},
            {n: float(s) for n, s in zip(names, se, strict=True)},
        )

    def implausible(self, basis, theta, beta, se):
        return "under 0.04 m/s^2" if np.max(np.abs(beta)) < 0.04 else ""


@dataclass
class AccelSpecificForce(Candidate):
    """The accelerometer reads specific force (eq 4.11): thrust over mass on z, about zero
    on x and y, instead of gravity in body axes (eq 4.13)."""

    def design(self, basis: Basis, theta: object) -> Design:
        g = basis.params.body.gravity_mps2
        php, thp = basis.phi_prior, basis.theta_prior
        thrust = basis.nominal.thrust_N.sum(axis=1)[basis.tick] / basis.params.body.mass_kg
        # On x and y the difference is g times the prior tilt, whose estimation error is also
        # in those channels' nominal residual with the opposite sign: that can only pull the
        # fitted fraction below zero, never towards the physical 1 that the sign rule wants.
        full = {
            "ax": g * np.sin(thp),
            "ay": -g * np.cos(thp) * np.sin(php),
            "az": thrust - g * np.cos(thp) * np.cos(php),
        }
        return Design([{k: basis.at_rows(k, v) for k, v in full.items()}])

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"_fraction": float(beta[0])}, {"_fraction": float(se[0])}

    def implausible(self, basis, theta, beta, se):
        return "" if 0.6 <= beta[0] <= 1.4 else "the fitted fraction is not near 1"

    def sim_spec(self, params):
        return ["accel_specific_force"]


@dataclass
class MagInclination(Candidate):
    """The field dips by ``deg``; a 2-axis compass in the craft's plane errs when tilted."""

    def _column(self, basis: Basis, incl_deg: float) -> np.ndarray:
        key = ("incl", round(incl_deg, 2))
        if key not in basis.cache:
            phi, theta = basis.smoothed_attitude()
            psi = basis.psi_prior
            nominal = _compass_reading_deg(phi, theta, psi, 0.0)
            tilted = _compass_reading_deg(phi, theta, psi, np.radians(incl_deg))
            diff = (tilted - nominal + 180.0) % 360.0 - 180.0
            basis.cache[key] = basis.at_rows("heading", diff / np.tan(np.radians(incl_deg)))
        return basis.cache[key]

    def design(self, basis: Basis, theta: object) -> Design:
        incl = 45.0 if theta is None else float(theta)  # type: ignore[arg-type]
        return Design([{"heading": self._column(basis, incl)}])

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


def _compass_reading_deg(
    phi: np.ndarray, theta: np.ndarray, psi: np.ndarray, incl_rad: float
) -> np.ndarray:
    """The 2-axis compass reading [deg] (= -psi level) of a field dipping by ``incl_rad``."""
    bx_n, bz_n = np.cos(incl_rad), np.sin(incl_rad)
    # R^T b with R = Rz(psi) Ry(theta) Rx(phi), body to NED.
    v1, v2, v3 = np.cos(psi) * bx_n, -np.sin(psi) * bx_n, bz_n
    w1 = np.cos(theta) * v1 - np.sin(theta) * v3
    w2 = v2
    w3 = np.sin(theta) * v1 + np.cos(theta) * v3
    by = np.cos(phi) * w2 + np.sin(phi) * w3
    return np.degrees(np.arctan2(by, w1))


@dataclass
class CompassSoftIron(Candidate):
    """Heading error a sin psi + b cos psi + c sin 2psi + d cos 2psi [deg]."""

    def design(self, basis: Basis, theta: object) -> Design:
        psi = basis.psi_prior
        funcs = (np.sin(psi), np.cos(psi), np.sin(2 * psi), np.cos(2 * psi))
        # The reading counts the other way round (reading = -(psi + error)).
        return Design([{"heading": -basis.at_rows("heading", np.degrees(f))} for f in funcs])

    def parameters(self, basis, theta, beta, se, theta_se):
        names = ("a", "b", "c", "d")
        return (
            {n: float(np.degrees(b)) for n, b in zip(names, beta, strict=True)},
            {n: float(np.degrees(s)) for n, s in zip(names, se, strict=True)},
        )

    def implausible(self, basis, theta, beta, se):
        psi = np.degrees(basis.psi_prior[basis.channels["heading"].rows])
        spread = np.percentile(psi, 95) - np.percentile(psi, 5)
        if spread < 60.0:
            return f"the heading spans only {spread:.0f} deg; a heading-dependent error needs turns"
        amplitude = np.degrees(np.max(np.abs(beta)))
        if amplitude > 30.0:
            return f"a {amplitude:.0f} deg amplitude is not a compass error"
        return "under 2 deg" if amplitude < 2.0 else ""


def library() -> list[Candidate]:
    """Every candidate, in the order that breaks exact ties (the likelier reading first)."""
    thrust_hint = (
        "a flight with long hovers at two heights and a height step separates ground effect, "
        "a constant mass and a battery ramp"
    )
    moment_hint = (
        "a roll or pitch doublet with the accelerometer's view of the tilt would separate a "
        "gyro scale error from an inertia (or yaw-torque) difference; this flight cannot"
    )
    lag_hint = (
        "sharp height steps or doublets separate a pure delay from a slower motor: a delay "
        "shifts every frequency, a lag rounds the fast ones"
    )
    c: list[Candidate] = [
        BatterySag("battery_sag", "time", ("rate_per_s",), "z", "time", thrust_hint, "thrust"),
        BatterySag("battery_sag", "charge", ("per_charge",), "z", "energy", thrust_hint, "thrust"),
        GroundEffect("ground_effect", "", ("k",), "z", "height", thrust_hint, "thrust"),
        Mass("mass", "", ("delta_kg",), "z", "time", thrust_hint, "thrust"),
    ]
    for m in (1, 2, 3, 4):
        axis = "q" if m in (1, 3) else "p"
        c.append(
            MotorGain(
                "motor_gain",
                f"motor {m}",
                ("scale",),
                axis,
                "throttle",
                "a yaw-free height step loads each motor differently and separates one motor's "
                "gain from a centre-of-mass offset",
                "thrust",
                motor=m,
            )
        )
    c += [
        Latency(
            "latency",
            "",
            (),
            "p",
            "throttle rate",
            lag_hint,
            "timing",
            grid_values=[*range(2, 32, 2), *range(32, 84, 4)],
        ),
        MotorLag(
            "motor_lag",
            "all motors",
            (),
            "p",
            "throttle rate",
            lag_hint,
            "timing",
            grid_values=[0.06, 0.09, 0.12, 0.14, 0.185, 0.21, 0.24, 0.28, 0.33, 0.40],
            motor=0,
        ),
    ]
    for m in (1, 2, 3, 4):
        c.append(
            MotorLag(
                "motor_lag",
                f"motor {m}",
                (),
                "p",
                "throttle rate",
                lag_hint,
                "timing",
                grid_values=[0.08, 0.12, 0.19, 0.24, 0.32],
                motor=m,
            )
        )
    c += [
        GyroScale("gyro_scale", "", ("x", "y", "z"), "p", "tilt", moment_hint, "moment"),
        Inertia("inertia", "", ("ix", "iy", "iz"), "p", "tilt", moment_hint, "moment"),
        ComOffset(
            "com_offset",
            "",
            ("x", "y"),
            "q",
            "throttle",
            "a height step changes the total thrust and so a centre-of-mass offset's moment",
            "moment",
        ),
        BladeFlapping(
            "blade_flapping",
            "",
            ("k_f",),
            "p",
            "tilt",
            "roll or pitch doublets change the speed quickly: they separate a moment against "
            "the velocity from a constant moment (centre of mass, a motor gain, a gyro drift) "
            "and from a moment scale (gyro scale, inertia)",
            "moment",
        ),
        GyroBiasDrift(
            "gyro_bias_drift",
            "",
            ("x", "y", "z"),
            "rest_p",
            "time",
            "rest on the floor before and after the flight pins a gyro drift",
            "gyro",
        ),
        AccelBias(
            "accel_bias",
            "",
            ("x", "y", "z"),
            "az",
            "time",
            "a rest on the floor (motors off) after the flight shows the x and y bias",
            "accel",
        ),
        AccelSpecificForce(
            "accel_specific_force",
            "",
            ("fraction",),
            "az",
            "throttle",
            "height steps make the thrust, and a specific-force reading, change",
            "accel",
        ),
        MagInclination(
            "mag_inclination",
            "",
            ("tan_incl",),
            "heading",
            "tilt",
            "roll and pitch doublets tilt the compass and expose the dip",
            "compass",
        ),
        CompassSoftIron(
            "compass_soft_iron",
            "",
            ("a", "b", "c", "d"),
            "heading",
            "heading",
            "a slow yaw turn through all headings maps a heading-dependent error",
            "compass",
        ),
    ]
    return c
