"""The candidate library: one small class per effect id of MODEL.md's last table.

A candidate builds its regressors from the flight (raw columns per channel, before the fixed
steps of :mod:`quadgs.analyzer.fit`), names its parameters with units, states the physically right
sign and the smallest size worth reporting, and says which manoeuvre would separate it from
the candidates it resembles. Nonlinear parameters (a delay, a time constant, a change time,
an inclination) are profiled over a grid (``grid``) or refined by fixed-point iteration of a
linearised column (``refine``).

The columns follow physics, not the simulator's code: battery sag is offered as a ramp in
time and as a ramp in charge drawn; ground effect is Cheeseman-Bennett's shape with a free
strength, so a different strength or a somewhat different shape still projects on it, and
what it leaves is caught by the residual tests.

Effects that this telemetry cannot see are not offered, and the report says so: the scale of
``rangefinder_bias`` (its entry in :mod:`quadgs.analyzer.registry` says why); its offset
shows at rest only when it reads high (the nominal rest count is clipped). Drag is seen
through the accelerometer it comes with: a specific-force reading of the drag force, which
is the tilt low-passed with the time constant m / c. ``blade_flapping`` acts through the
horizontal velocity, which no channel measures, but as a moment: the gyros carry the
tilt-integrated velocity's fast changes. ``compass_bias`` is offered on one assumption,
stated in its finding: that the vehicle was set down facing north, as a simulator's zero
state is (MODEL.md does not say); otherwise a constant heading offset needs a reference
heading.

The yaw axis (``yaw_torque`` and the z blocks of ``gyro_scale`` and ``inertia``) has no
command to answer, so its regressor is driven by the noise it is compared with; it enters by
instrumental variables (:func:`yaw_design`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline
from scipy.signal import lfilter

from quadgs.analyzer.flight import runs
from quadgs.analyzer.model import Basis, rest_range_reading_m

Columns = dict[str, np.ndarray]

#: Lag [control ticks] of an instrument: the AR(2) whitening spreads each processed sample
#: over two earlier ones, and a written width carries the noise of its own tick's sensors.
IV_LAG_TICKS = 3


@dataclass
class Design:
    """A candidate's regressors at one value of its nonlinear parameter.

    ``linear``: one raw column set per free coefficient; ``offset``: a fixed part (the
    difference between the nominal prediction and the prediction with the parameter),
    subtracted with coefficient 1; ``instruments``: when given, values at each sample built
    only from data at least :data:`IV_LAG_TICKS` ticks earlier, and the linear columns enter
    through two-stage least squares on them (:func:`analyzer.fit.two_stage`).
    """

    linear: list[Columns]
    offset: Columns | None = None
    instruments: list[Columns] = field(default_factory=list)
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
    #: Candidates naming the same ``shared_column`` explain one and the same regressor: at
    #: most one of them is accepted, and they are offered after the others.
    shared_column: str = ""
    #: Effect ids that, once accepted, leave this candidate nothing of its own to explain.
    excluded_by: tuple[str, ...] = ()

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

    def extra_dof(self, theta: object) -> int:
        """Parameters the fit chose besides its linear coefficients (for the criterion)."""
        return 0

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

    def remarks(self, basis: Basis, params: dict[str, float]) -> str:
        """Plain words the finding adds after its fit (what a pilot would notice; '' none)."""
        return ""

    def unrevealed_ties(self, basis: Basis) -> list[str]:
        """Effect ids this flight cannot tell the effect from, whatever the fit gains."""
        return []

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
#: Largest thrust loss [fraction] a battery sag may reach by the end of a flight. Thrust
#: effects of different shapes (a ramp, a step, a height profile) are nearly collinear near
#: hover: fitted together as stand-ins for an effect the library misses, two of them can
#: run to large opposite values (a 0.4 kg lighter vehicle with a 70 % weaker pack) that fit
#: a small difference. A real pack loses a few percent in a flight of minutes.
SAG_MAX_LOSS = 0.3
#: Largest mass change [fraction of the nominal mass] read as a payload (see SAG_MAX_LOSS).
MASS_MAX_FRACTION = 0.25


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


@dataclass
class GroundEffect(Candidate):
    """Thrust x 1 / (1 - k (R / 4 z_r)^2), z_r each rotor's height (Cheeseman-Bennett)."""

    def _gain_columns(self, basis: Basis, k0: float) -> list[Columns]:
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

            def gain(h_m: np.ndarray) -> np.ndarray:
                c = (radius / (4.0 * np.maximum(h_m, 0.03))) ** 2
                c = np.where(h > 0.7, 0.0, c)
                return c / np.maximum(1.0 - k0 * c, 0.2)

            thrust = basis.nominal.thrust_N
            d_rotor = np.zeros_like(thrust)
            for i, (x, y) in enumerate(layout):
                d_rotor[:, i] = thrust[:, i] * gain(
                    h + np.sin(theta) * x - np.cos(theta) * np.sin(phi) * y
                )
            # The gain's roll and pitch moments are one nuisance column, free beside the
            # tested height column: near the floor every motor's share of the control moment
            # grows with the gain, and the lower rotor lifts more. Left out, they were taken
            # by an inertia 50-98 % low or a centre-of-mass offset. Their size hangs on the
            # tilt estimate's error at the rotors' 0.29 m arm (fitted with the strength, the
            # gyro channels pulled k = 2 to 1.56), so k is read from the height alone. The
            # common gain and the tilt's differential are not split: the controller's
            # differential thrust answers the tilt, and the two columns' coefficients ran
            # to -18 and 0.7 on a k = 2 flight.
            full = thrust_columns(basis, d_rotor)
            basis.cache[key] = [
                {"z": full["z"]},
                {a: full[a] for a in ("p", "q") if a in full},
            ]
        return basis.cache[key]  # type: ignore[return-value]

    def design(self, basis: Basis, theta: object) -> Design:
        k0 = 1.0 if theta is None else float(theta)  # type: ignore[arg-type]
        columns = [c for c in self._gain_columns(basis, k0) if c]
        return Design(columns, tested=1)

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
    """The mass differs by delta_kg, from the start or from a take-off after a landing."""

    def grid(self, basis: Basis) -> Sequence[object]:
        # A payload is put on or taken off while the vehicle sits on the floor (it has no
        # release to drop one in flight): the change times are the take-offs after a
        # landing. A step free to fall anywhere in flight was the stand-in of a weak
        # motor's, a ground effect's or a gyro error's thrust deficit over part of a flight.
        f = basis.flight
        take_offs = [float(f.t_s[start]) for start, _ in runs(f.airborne)[1:]]
        return [None, *take_offs]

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

    def extra_dof(self, theta: object) -> int:
        # A free change time is a parameter too (pitfall: steps overfit drifts).
        return 0 if theta is None else 1

    def parameters(self, basis, theta, beta, se, theta_se):
        out = {"delta_kg": float(beta[0])}
        unc = {"delta_kg": float(se[0])}
        if theta is not None:
            out["_change_time_s"] = float(theta)  # type: ignore[arg-type]
            unc["_change_time_s"] = float(theta_se)
        return out, unc

    def implausible(self, basis, theta, beta, se):
        limit_kg = MASS_MAX_FRACTION * basis.params.body.mass_kg
        if abs(beta[0]) > limit_kg:
            return (
                f"{1000 * beta[0]:+.0f} g is more than {100 * MASS_MAX_FRACTION:.0f} % of the "
                "vehicle: not a payload it carries or drops"
            )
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


def _tilt_highpass(basis: Basis) -> Columns:
    """The gyro-integrated tilt above the reference's level time constant, as the x and y
    accelerometer channels see a fractional error of it [m/s^2 per unit fraction]."""
    if ("tilt_hp",) not in basis.cache:
        g = basis.params.body.gravity_mps2
        phr, thr = basis.tilt_reference()
        cos_tilt = np.cos(phr) * np.cos(thr)
        out = {}
        for name, angle, factor in (("ax", thr, g * np.cos(thr)), ("ay", phr, -g * cos_tilt)):
            # The reference's low-pass part follows the EKF, which the accelerometer holds
            # right at low frequency; above it the integral carries the gyro's scale.
            hp = angle - basis.level_lowpass(angle)
            out[name] = basis.at_rows(name, factor * hp)
        basis.cache[("tilt_hp",)] = out
    return basis.cache[("tilt_hp",)]  # type: ignore[return-value]


@dataclass
class GyroScale(Candidate):
    """Measured rate = scale x rate, per axis.

    In the rate channels the same column as an inertia error; the accelerometers separate
    them: the gyro-integrated tilt is scale times the tilt that the (gravity-reading) x and
    y accelerometers see, while with an inertia error the two agree.
    """

    def design(self, basis: Basis, theta: object) -> Design:
        tilt = _tilt_highpass(basis)
        return Design(
            [
                {"p": _rate_column(basis, "p"), "ay": tilt["ay"]},
                {"q": _rate_column(basis, "q"), "ax": tilt["ax"]},
            ]
        )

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


# ------------------------------------------------------------- the yaw axis (instruments)
def yaw_design(basis: Basis) -> Design:
    """The yaw rate's response to the modelled thrust yaw moment, with its instruments.

    With no yaw command the yaw moment is mostly the controller's answer to the gyro and
    compass noise, so the column (the moment over Iz, integrated in level form) is driven by
    the noise of the residual it is compared with, and least squares is biased. Two-stage
    least squares on instruments from :data:`IV_LAG_TICKS` ticks earlier removes that: the
    column then, and the yaw moment that the widths written then are heading to (the
    rotors' 0.162 s lag carries both into the present), plus a constant.
    """
    if ("yaw",) not in basis.cache:
        body, rotor, motor = basis.params.body, basis.params.rotor, basis.params.motor
        k_t = rotor.thrust_coeff_N_per_radps2
        arm = rotor.yaw_arm_m / body.inertia_kgm2[2]
        yaw_acc = basis.accelerations(basis.nominal.thrust_N)["r"]
        level = basis.integrate_once(yaw_acc)
        pwm = basis.flight.pwm_us
        thrust_target = np.stack(
            [
                k_t * np.where(pwm[:, i] > 0, motor.omega_ss_radps(pwm[:, i], i), 0.0) ** 2
                for i in range(4)
            ],
            axis=1,
        )
        target = arm * (thrust_target @ np.array([1.0, -1.0, 1.0, -1.0]))
        rows = basis.channels["r"].rows
        lagged = np.maximum(rows - IV_LAG_TICKS, 0)
        instruments: list[Columns] = [
            {"r": level[lagged]},
            # The widths written on the tick before: the last ones acting at that time.
            {"r": target[np.maximum(lagged - 1, 0)]},
            {"r": np.ones(len(rows))},
        ]
        basis.cache[("yaw",)] = Design([{"r": level[rows]}], None, instruments)
    return basis.cache[("yaw",)]  # type: ignore[return-value]


@dataclass
class YawTorque(Candidate):
    """The rotors' reaction torque per newton of thrust, K = K_M / K_T, differs from 0.026 m:
    the yaw rate answers the motors' yaw moment by K / K_nominal."""

    def design(self, basis: Basis, theta: object) -> Design:
        return yaw_design(basis)

    def parameters(self, basis, theta, beta, se, theta_se):
        k0 = basis.params.rotor.yaw_arm_m
        return {"k": float(k0 * (1 + beta[0]))}, {"k": float(k0 * se[0])}

    def implausible(self, basis, theta, beta, se):
        return _yaw_scale_implausible(beta[0])


@dataclass
class GyroScaleZ(Candidate):
    """The yaw gyro's scale factor differs: the measured yaw rate is scale x rate."""

    def design(self, basis: Basis, theta: object) -> Design:
        return yaw_design(basis)

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"z": float(1 + beta[0])}, {"z": float(se[0])}

    def implausible(self, basis, theta, beta, se):
        return _yaw_scale_implausible(beta[0])

    def sim_spec(self, params):
        return [f"gyro_scale:x=1,y=1,z={params['z']:.6g}"]


@dataclass
class InertiaZ(Candidate):
    """Iz differs: the yaw rate answers the yaw moment by Iz_nominal / Iz."""

    def design(self, basis: Basis, theta: object) -> Design:
        return yaw_design(basis)

    def parameters(self, basis, theta, beta, se, theta_se):
        iz0 = basis.params.body.inertia_kgm2[2]
        return {"iz": float(iz0 / (1 + beta[0]))}, {"iz": float(iz0 * se[0] / (1 + beta[0]) ** 2)}

    def implausible(self, basis, theta, beta, se):
        return _yaw_scale_implausible(beta[0])

    def sim_spec(self, params):
        return [f"inertia:scale=1,iz={params['iz']:.6g}"]


def _yaw_scale_implausible(beta: float) -> str:
    """The yaw response's scale: positive, within a factor 2, and at least 3 % off."""
    if not -0.5 < beta < 1.0:
        return "a yaw response off by more than a factor 2"
    return "within 3 % of the nominal yaw response" if abs(beta) < 0.03 else ""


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
    g = basis.params.body.gravity_mps2
    T = basis.params.firmware.period_s
    phi, theta = basis.smoothed_attitude()
    accel = g * (-np.sin(theta) + 1j * np.cos(theta) * np.sin(phi))
    vel = np.zeros(basis.flight.n, dtype=complex)
    for start, stop in runs(basis.flight.airborne):
        # In a frame turned by the yaw angle so far the velocity is a plain sum:
        # w_k e^{i yaw_k} = sum over j < k of T a_j e^{i yaw_(j+1)}.
        # The debiased yaw rate: a drifting yaw gyro would turn the velocity round.
        r = basis.rates_debiased[:, 2]
        yaw = np.concatenate([[0.0], np.cumsum(r[start : stop - 1]) * T])
        turned = T * accel[start : stop - 1] * np.exp(1j * yaw[1:])
        vel[start + 1 : stop] = np.cumsum(turned) * np.exp(-1j * yaw[1:])
    return vel.real, vel.imag


def _cubic_splines(t_s: np.ndarray, t0_s: float, t1_s: float, spacing_s: float) -> np.ndarray:
    """Cubic B-splines with uniform knots at most ``spacing_s`` apart spanning [t0, t1],
    evaluated at ``t_s`` (zero outside): ``(count, len(t_s))``."""
    pieces = max(1, int(np.ceil((t1_s - t0_s) / spacing_s)))
    h = (t1_s - t0_s) / pieces
    knots = t0_s + h * np.arange(-3, pieces + 4)
    # Against the knots themselves: t0 + h * pieces can round to just below t1.
    inside = (t_s >= knots[3]) & (t_s <= knots[-4])
    out = np.zeros((pieces + 3, len(t_s)))
    dm = BSpline.design_matrix(t_s[inside], knots, 3).toarray()
    out[:, inside] = dm.T
    return out


# ---------------------------------------------------------------------- sensor effects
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

    def design(self, basis: Basis, theta: object) -> Design:
        g = basis.params.body.gravity_mps2
        err = self._tilt_error(basis)
        cols = []
        for axis, acc, sign in (("p", "ay", -g), ("q", "ax", g)):
            c: Columns = {}
            rest = f"rest_{axis}"
            if rest in basis.channels:
                # The landed gyro reads the bias itself; the in-flight view is a
                # linearisation that a large drift (tens of degrees of tilt error) breaks.
                c[rest] = basis.channels[rest].t_s
            elif acc in basis.channels:
                c[acc] = sign * basis.at_rows(acc, err)
            cols.append(c)
        cols.append(_yaw_drift_columns(basis))
        return Design(cols)

    def parameters(self, basis, theta, beta, se, theta_se):
        names = ("x", "y", "z")
        out = {n: float(np.degrees(b)) for n, b in zip(names, beta, strict=True)}
        unc = {n: float(np.degrees(s)) for n, s in zip(names, se, strict=True)}
        return out, unc

    def implausible(self, basis, theta, beta, se):
        return "under 0.01 deg/s per s" if np.degrees(np.max(np.abs(beta))) < 0.01 else ""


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


def _specific_force_offset(basis: Basis, tau_s: float) -> Columns:
    """Specific-force reading minus the nominal one [m/s^2] with drag time constant tau_s.

    With drag c the body-x velocity obeys ``u' = -g sin(theta) - u / tau`` (tau = m / c) and
    the accelerometer reads the drag force over mass, ``u / tau``: the gravity reading of eq
    4.13 low-passed with tau. Without drag (tau infinite) x and y read no tilt at all. On z
    the reading is thrust over mass instead of gravity's component. (The EKF, corrected by
    that reading, then misjudges the tilt and so the thrust's vertical part in the height
    channel; that column is not offered: it is second order in a tilt that only the drifting
    gyro integral knows, and the precise height channel punishes the drift's error.)
    """
    key = ("specific_force", tau_s)
    if key not in basis.cache:
        grav = basis.accel_gravity
        out = {}
        for name in ("ax", "ay"):
            if np.isinf(tau_s):
                reading = np.zeros_like(grav[name])
            else:
                a = float(np.exp(-basis.params.firmware.period_s / tau_s))
                reading, _ = lfilter([1.0 - a], [1.0, -a], grav[name], zi=[a * grav[name][0]])
            out[name] = basis.at_rows(name, reading - grav[name])
        thrust = basis.nominal.thrust_N.sum(axis=1)[basis.tick] / basis.params.body.mass_kg
        out["az"] = basis.at_rows("az", thrust - grav["az"])
        basis.cache[key] = out
    return basis.cache[key]  # type: ignore[return-value]


@dataclass
class AccelSpecificForce(Candidate):
    """The accelerometer reads specific force (eq 4.11): thrust over mass on z, about zero
    on x and y, instead of gravity in body axes (eq 4.13).

    The x and y channels compare the reading with the gyro-integrated tilt, which the
    accelerometer does not fool (the EKF's attitude it does)."""

    def design(self, basis: Basis, theta: object) -> Design:
        return Design([], _specific_force_offset(basis, float("inf")))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {}, {}

    def sim_spec(self, params):
        return ["accel_specific_force"]


@dataclass
class Drag(Candidate):
    """Translational drag ``F = -c (u, v)`` [N s/m], seen by the specific-force accelerometer
    it comes with (MODEL.md): x and y read the tilt low-passed with tau = m / c, profiled."""

    def design(self, basis: Basis, theta: object) -> Design:
        return Design([], _specific_force_offset(basis, float(theta)))  # type: ignore[arg-type]

    def parameters(self, basis, theta, beta, se, theta_se):
        m = basis.params.body.mass_kg
        tau = float(theta)  # type: ignore[arg-type]
        unc = m * theta_se / tau**2 if np.isfinite(theta_se) else float("nan")
        return {"c": m / tau, "_tau_s": tau}, {"c": float(unc), "_tau_s": float(theta_se)}

    def implausible(self, basis, theta, beta, se):
        c = basis.params.body.mass_kg / float(theta)  # type: ignore[arg-type]
        return "c under 0.05 N s/m reads like no drag" if c < 0.05 else ""

    def sim_spec(self, params):
        return [f"drag:c={params['c']:.6g}"]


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

    In flight the EKF's prior; over the take-off window the gyro's yaw, placed on the
    prior's mean over the window's airborne part: before take-off the estimate may still
    be converging from its start value (the v2 EKF starts at 0 and takes about half a
    second to reach a start facing away from north), while the vehicle has not moved.
    """
    ch = basis.channels[name]
    if name != "heading_turn":
        return basis.psi_prior[ch.rows]
    key = ("turn_heading",)
    if key not in basis.cache:
        gyro = np.radians(basis.psi_gyro_deg[ch.rows])
        air = basis.flight.airborne[ch.rows]
        diff = basis.psi_prior[ch.rows][air] - gyro[air]
        anchor = np.arctan2(np.mean(np.sin(diff)), np.mean(np.cos(diff))) if air.any() else 0.0
        basis.cache[key] = gyro + anchor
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


#: Smallest range-finder offset [m] worth reporting (five times the printed resolution).
RANGE_OFFSET_MIN_M = 0.005
