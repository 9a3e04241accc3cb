"""The candidate machinery: the :class:`Candidate` base, :class:`Design` and shared columns.

Every effect's candidate class(es) live in its module of :mod:`quadgs.effects`; here are what
they build on and the column helpers several of them share. A candidate builds its regressors
from the flight (raw columns per channel, before the fixed steps of :mod:`quadgs.analyzer.fit`),
names its parameters with units, states the physically right sign and the smallest size worth
reporting, and says which manoeuvre would separate it from the candidates it resembles.
Nonlinear parameters (a delay, a time constant, a change time, an inclination) are profiled over
a grid (``grid``) or refined by fixed-point iteration of a linearised column (``refine``).

The columns follow physics, not the simulator's code: battery sag is offered as a ramp in
time and as a ramp in charge drawn; ground effect is Cheeseman-Bennett's shape with a free
strength, so a different strength or a somewhat different shape still projects on it, and
what it leaves is caught by the residual tests.

Effects that this telemetry cannot see are not offered, and the report says so: the scale of
``rangefinder_bias`` (its module in :mod:`quadgs.effects` says why); its offset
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

from quadgs.analyzer.fit import prepare_channel
from quadgs.analyzer.model import Basis, first_order_lowpass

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
    #: For a fixed offset (no free coefficients): channel groups that must each show it, with
    #: a factor of their own near 1 (``select.OFFSET_FACTOR``); empty: tested as a whole.
    offset_parts: tuple[tuple[str, ...], ...] = ()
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

    def conflicts_with(self, accepted: Candidate) -> bool:
        """True if this candidate may not join a model that holds ``accepted`` for a reason
        of the two variants (the registry's effect-level rules aside)."""
        return False

    def unrevealed_ties(self, basis: Basis) -> list[str]:
        """Effect ids this flight cannot tell the effect from, whatever the fit gains."""
        return []

    def sim_spec(self, params: dict[str, float]) -> list[str]:
        """The simulator's effect specs for a corrected replay."""
        keys = [k for k in params if not k.startswith("_")]
        return [self.effect + ":" + ",".join(f"{k}={params[k]:.6g}" for k in keys)]


def thrust_columns(basis: Basis, d_thrust_N: np.ndarray) -> Columns:
    """Height and gyro columns of a thrust perturbation ``(G, 4)`` [N]."""
    return basis.dynamic_columns(basis.accelerations(d_thrust_N))


def specific_force_thrust_column(basis: Basis, d_specific_force_mps2: np.ndarray) -> Columns:
    """The z accelerometer's column [m/s^2] of a change in thrust over mass on the grid, when
    the accelerometer reads specific force (:func:`gravity_reference` false); else none.

    A specific-force z accelerometer reads the true thrust over the true mass at every tilt,
    so a payload, a weak motor or the floor's gain shows there directly. The height channel
    sees the same change only through the thrust's vertical part, and on such a flight the
    firmware's tilt, which the accelerometer fooled, is 9-16 deg rms off the true one: a
    1-4 % error of that part that buried a 53 g lighter vehicle (5 % of its thrust) on
    standard-set flight 33, whose z accelerometer read the 0.55 m/s^2 of it directly.
    """
    if gravity_reference(basis):
        return {}
    return {"az": basis.at_rows("az", d_specific_force_mps2[basis.tick])}


def replay_offset(basis: Basis, key: tuple, **kwargs: object) -> Columns:
    """The nominal columns' change when the twin is replayed with ``kwargs`` (cached by key)."""
    if key not in basis.cache:
        replay = basis.replay(**kwargs)  # type: ignore[arg-type]
        alt = basis.dynamic_columns(basis.nominal_accelerations(replay))
        nominal = basis.nominal_columns
        basis.cache[key] = {name: alt[name] - nominal[name] for name in alt}
    return basis.cache[key]


def rate_column(basis: Basis, axis: str, thrust_only: bool = False) -> np.ndarray:
    """The gyro column of the modelled angular acceleration on ``axis`` (thrust moments only
    with ``thrust_only``)."""
    key = ("rate", axis, thrust_only)
    if key not in basis.cache:
        if thrust_only:
            acc = basis.accelerations(basis.nominal.thrust_N)
        else:
            acc = basis.nominal_accelerations()
        basis.cache[key] = basis.dynamic_columns({axis: acc[axis]})[axis]
    return basis.cache[key]


def measured_rate_design(basis: Basis, axes: Sequence[str]) -> Design:
    """The gyro channels' own readings as the column of a rate scale, with instruments.

    A gyro scale error or an inertia scales the vehicle's true rate, which is the nominal
    model's rate plus what every other moment contributes. Where another moment is large (a
    trimmed weak motor, a blade-flapping moment the controller answers) the nominal rate is
    far from the true one, so a column built from it reads that other moment and loses the
    scale. The reading itself is the true rate times the gyro's scale; its own noise, which
    it shares with the residual, is removed by two-stage least squares on the reading
    :data:`IV_LAG_TICKS` ticks earlier, the nominal model's rate (built from the written
    widths only) and a constant. One column set per axis of ``axes``.
    """
    key = ("measured_rate", tuple(axes))
    if key not in basis.cache:
        linear: list[Columns] = []
        instruments: list[Columns] = []
        for axis in axes:
            rows = basis.channels[axis].rows
            reading = basis.flight.col[axis]
            lagged = np.maximum(rows - IV_LAG_TICKS, 0)
            linear.append({axis: reading[rows]})
            instruments += [
                {axis: reading[lagged]},
                {axis: rate_column(basis, axis)},
                {axis: np.ones(len(rows))},
            ]
        basis.cache[key] = Design(linear, None, instruments)
    return basis.cache[key]  # type: ignore[return-value]


def take_off_turn_deg(basis: Basis) -> float:
    """How far the take-off turn sweeps the gyro-integrated yaw [deg]: its 2nd to 98th
    percentile over the ``heading_turn`` channel, 0 where the flight has none."""
    turn = basis.channels.get("heading_turn")
    if turn is None or turn.n == 0:
        return 0.0
    psi = basis.psi_gyro_deg[turn.rows]
    return float(np.ptp(np.percentile(psi, [2, 98])))


def every_axis_rate_design(basis: Basis) -> Design:
    """:func:`measured_rate_design` for one scale per roll and pitch axis, with the yaw gyro's
    reading at their mean: half the ``r`` column on each. An every-axis gyro scale or inertia
    moves all three axes together; left out, the yaw reading's share went to whatever yaw
    column the model had (a yaw torque beside a gyro scale read K times the scale)."""
    key = ("every_axis_rate",)
    if key not in basis.cache:
        rates = measured_rate_design(basis, ("p", "q", "r"))
        half_r = 0.5 * rates.linear[2]["r"]
        linear = [{**rates.linear[0], "r": half_r}, {**rates.linear[1], "r": half_r}]
        basis.cache[key] = Design(linear, None, rates.instruments)
    return basis.cache[key]  # type: ignore[return-value]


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


def yaw_scale_implausible(beta: float) -> str:
    """The yaw response's scale: positive, within a factor 2, and at least 3 % off."""
    if not -0.5 < beta < 1.0:
        return "a yaw response off by more than a factor 2"
    return "within 3 % of the nominal yaw response" if abs(beta) < 0.03 else ""


#: Drag time constants m / c [s] a drag is read at (the realistic drag coefficients of
#: 0.05-0.5 N s/m on the 0.9 kg vehicle, and stronger).
DRAG_TAU_GRID_S = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.5, 8.0, 10.0, 13.0, 16.0)


def specific_force_offset(basis: Basis, tau_s: float) -> Columns:
    """Specific-force reading minus the nominal one [m/s^2] with drag time constant tau_s.

    With drag c the body-x velocity obeys ``u' = -g sin(theta) - u / tau`` (tau = m / c) and
    the accelerometer reads the drag force over mass, ``u / tau``: the gravity reading of eq
    4.13 low-passed with tau, of the tilt the vehicle flies (:meth:`Basis.tilt_detrended`),
    less the nominal reading of the tilt reference, which a drifting gyro carries tens of
    degrees off: low-passed from the reference, a drag's reading met that error, which the
    zero reading below takes whole, and accel_specific_force was named for a drag beside a
    drift (standard-set flight 24). Without drag (tau infinite) x and y read no tilt at all. On z
    the reading is thrust over mass instead of gravity's component. (The EKF, corrected by
    that reading, then misjudges the tilt and so the thrust's vertical part in the height
    channel; that column is not offered: it is second order in a tilt that only the drifting
    gyro integral knows, and the precise height channel punishes the drift's error.)
    """
    key = ("specific_force", tau_s)
    if key not in basis.cache:
        grav = basis.accel_gravity
        g = basis.params.body.gravity_mps2
        phd, thd = basis.tilt_detrended()
        true_grav = {"ax": -g * np.sin(thd), "ay": g * np.cos(thd) * np.sin(phd)}
        out = {}
        for name in ("ax", "ay"):
            if np.isinf(tau_s):
                reading = np.zeros_like(grav[name])
            else:
                pole = float(np.exp(-basis.params.firmware.period_s / tau_s))
                reading = first_order_lowpass(true_grav[name], pole)
            out[name] = basis.at_rows(name, reading - grav[name])
        thrust = basis.nominal.thrust_N.sum(axis=1)[basis.tick] / basis.params.body.mass_kg
        out["az"] = basis.at_rows("az", thrust - grav["az"])
        basis.cache[key] = out
    return basis.cache[key]  # type: ignore[return-value]


#: The z accelerometer reads specific force when the specific-force reading's factor on it
#: (0: gravity's reading, 1: specific force's) reaches this and ...
SPECIFIC_FORCE_MIN_FACTOR = 0.5
#: ... that many standard errors.
SPECIFIC_FORCE_MIN_SE = 3.0


def gravity_reference(basis: Basis) -> bool:
    """True when the accelerometers read gravity in body axes (eq 4.13), the firmware's
    assumption, rather than specific force (eq 4.11).

    A specific-force accelerometer reads the drag force on x and y (the tilt low-passed
    with m / c, several seconds) or, without drag, nothing of the tilt: the one sensor that
    sees the tilt without the gyros then does not, and a gyro scale and an inertia give the
    same telemetry in roll and pitch. The z accelerometer tells the two readings apart: it
    reads thrust over mass instead of gravity's component, with or without drag (on x and
    y a drifting gyro or blade flapping can pass for a drag's low-passed tilt). The
    specific-force z reading's factor on the prepared (whitened) channel is 0.63-1.13 on the
    13 standard-set flights that carry one and at most 0.23 on the other 27; it must reach
    :data:`SPECIFIC_FORCE_MIN_FACTOR` and :data:`SPECIFIC_FORCE_MIN_SE` standard errors (a
    hover's z reading hardly differs between the two).
    """
    key = ("gravity_reference",)
    if key not in basis.cache:
        ch = basis.channels.get("az")
        reads_gravity = True
        if ch is not None and ch.n > 20:
            prep = prepare_channel(ch)
            y = prep.apply(ch.y)
            off = prep.apply(specific_force_offset(basis, float("inf"))["az"])
            info = float(off @ off)
            if info > 0:
                factor = float(y @ off) / info
                reads_gravity = not (
                    factor >= SPECIFIC_FORCE_MIN_FACTOR
                    and factor * np.sqrt(info) >= SPECIFIC_FORCE_MIN_SE
                )
        basis.cache[key] = reads_gravity
    return bool(basis.cache[key])
