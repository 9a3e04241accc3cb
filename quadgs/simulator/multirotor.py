"""A generic multirotor (4, 6 or 8 motors) with a PX4-like cascade, for analyses of vehicles
that are not the thesis vehicle.

Pure numpy: no I/O, no threads. The airframe is a flat star of motors in PX4's numbering
(quad X, hexa X, octo X), thrust ``T_i = eta_i T_max n_i^2`` with the rotor speed ``n_i``
(0-1) a first-order lag of ``u_i V / V_0`` (an ESC that sets speed proportional to command and
supply voltage), yaw torque ``s_i c_q T_i``. The controller is PX4's shape: position P ->
velocity PID -> thrust vector and attitude setpoint, attitude P -> rate PID -> normalised
moments, then a pseudo-inverse mixer with thrust ``(u_i)^2`` linearisation and airmode-like
desaturation. The left-out effects (:class:`MultirotorEffects`) are what the foreign-vehicle
analyzer must find.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

G_MPS2 = 9.80665

#: Motor angle [deg, from forward towards right] and spin (+1 CCW seen from above: its
#: reaction torque yaws the body clockwise, +z in FRD) in PX4's numbering, motor 1 first.
FRAMES: dict[str, tuple[tuple[float, int], ...]] = {
    "quad_x": ((45.0, 1), (225.0, 1), (315.0, -1), (135.0, -1)),
    "hexa_x": ((90.0, -1), (270.0, 1), (330.0, -1), (150.0, 1), (30.0, 1), (210.0, -1)),
    "octo_x": (
        (22.5, 1),
        (202.5, 1),
        (337.5, -1),
        (157.5, -1),
        (67.5, -1),
        (247.5, -1),
        (112.5, 1),
        (292.5, 1),
    ),
}
FRAME_OF_MOTORS = {4: "quad_x", 6: "hexa_x", 8: "octo_x"}


def frame_geometry(frame: str, arm_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Motor positions and spins of a frame.

    Parameters
    ----------
    frame : str
        A key of :data:`FRAMES`.
    arm_m : float
        Distance of each motor from the centre [m].

    Returns
    -------
    xy_m : numpy.ndarray
        ``(M, 2)`` motor positions, forward and right [m].
    spin : numpy.ndarray
        ``(M,)`` +1 for counter-clockwise rotors (seen from above), -1 for clockwise.
    """
    ang = np.radians([a for a, _ in FRAMES[frame]])
    xy = arm_m * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return xy, np.array([s for _, s in FRAMES[frame]], float)


def moment_matrix(xy_m: np.ndarray, spin: np.ndarray, cq_m: float) -> np.ndarray:
    """Roll, pitch and yaw moment [N m] per newton of each motor's thrust, ``(3, M)``.

    A motor at (x, y) pushing up (-z in FRD) rolls the body by ``-y T`` and pitches it by
    ``x T``; its reaction torque is ``s c_q T``.
    """
    return np.stack([-xy_m[:, 1], xy_m[:, 0], spin * cq_m])


@dataclass(frozen=True)
class MultirotorParams:
    """One airframe.

    Attributes
    ----------
    n_motors : int
        4, 6 or 8 (PX4's quad X, hexa X, octo X).
    mass_kg : float
        Take-off mass [kg].
    arm_m : float
        Motor distance from the centre [m].
    hover_command : float
        Normalised motor command (0-1) that hovers the nominal vehicle on a full battery.
    motor_tau_s : float
        Rotor speed time constant [s].
    cq_m : float
        Yaw torque per thrust [m].
    voltage_v : float
        Full-battery voltage [V].
    motor_spread : tuple of float
        Per-motor thrust factors of a healthy airframe (manufacturing spread), ``()`` = all 1.
    com_offset_m : tuple of float
        Centre of mass forward and right of the motors' centre [m].
    """

    n_motors: int = 4
    mass_kg: float = 1.5
    arm_m: float = 0.25
    hover_command: float = 0.5
    motor_tau_s: float = 0.04
    cq_m: float = 0.016
    voltage_v: float = 16.0
    motor_spread: tuple[float, ...] = ()
    com_offset_m: tuple[float, float] = (0.0, 0.0)

    @property
    def frame(self) -> str:
        """PX4 frame name of the motor count."""
        return FRAME_OF_MOTORS[self.n_motors]

    @property
    def thrust_max_n(self) -> float:
        """One motor's thrust at full command on a full battery [N]."""
        return self.mass_kg * G_MPS2 / (self.n_motors * self.hover_command**2)

    @property
    def inertia_kgm2(self) -> np.ndarray:
        """Diagonal inertia [kg m^2] of a flat star frame with a central body."""
        ixx = 0.25 * self.mass_kg * self.arm_m**2
        return np.array([ixx, ixx, 1.8 * ixx])


@dataclass(frozen=True)
class MultirotorEffects:
    """What the nominal identified model leaves out; each default is "absent".

    Attributes
    ----------
    weak_motor : int
        1-based motor (the log's numbering) that makes less thrust, 0 = none.
    weak_loss : float
        Fraction of that motor's thrust lost at any command [-].
    weak_from_s : float
        Time [s] from which the motor is weak (0 = the whole flight): a failing motor.
    battery_sag : float
        Fraction of the voltage lost by the end of a 60 s hover-equivalent flight [-].
    mass_scale : float
        Flight mass over the airframe's nominal mass [-] (a payload, against a reference).
    ground_effect_k : float
        Cheeseman-Bennett factor: thrust ``/(1 - k (R / 4 h)^2)`` at rotor height ``h``.
    rotor_radius_m : float
        Rotor radius R [m] of the ground effect.
    drag_per_s : float
        Linear rotor drag: body-horizontal force ``-m d v`` [1/s].
    """

    weak_motor: int = 0
    weak_loss: float = 0.0
    weak_from_s: float = 0.0
    battery_sag: float = 0.0
    mass_scale: float = 1.0
    ground_effect_k: float = 0.0
    rotor_radius_m: float = 0.12
    drag_per_s: float = 0.0


@dataclass(frozen=True)
class Leg:
    """One piece of the flight plan: go to ``target_ned_m`` in ``duration_s`` (minimum jerk)."""

    target_ned_m: tuple[float, float, float]
    duration_s: float
    yaw_rad: float = 0.0


@dataclass
class MultirotorFlight:
    """A simulated flight as the log would hold it (all arrays per logged sample).

    Attributes
    ----------
    t_s : numpy.ndarray
        Time since the first sample [s].
    motor_command : numpy.ndarray
        ``(n, M)`` normalised motor commands (0-1), PX4 numbering.
    columns : dict of str to numpy.ndarray
        Position, velocity (NED) [m, m/s], quaternion (body to NED, scalar first), body rates
        [rad/s], accelerometer (body FRD specific force) [m/s^2], height above the floor [m],
        attitude setpoint (roll, pitch, yaw) [rad], battery voltage [V], armed flag.
    params : MultirotorParams
    effects : MultirotorEffects
    """

    t_s: np.ndarray
    motor_command: np.ndarray
    columns: dict[str, np.ndarray]
    params: MultirotorParams
    effects: MultirotorEffects
    lost_control_s: float | None = None
    notes: list[str] = field(default_factory=list)


def random_plan(rng: np.random.Generator, aggressive: bool, low_hover: bool) -> list[Leg]:
    """A flight plan: take-off, hovers, forward legs, climbs, an optional low hover, landing.

    Parameters
    ----------
    rng : numpy.random.Generator
    aggressive : bool
        Short, fast legs (tilts up to about 35 deg) and quick turns.
    low_hover : bool
        Include a hover 0.25-0.6 m above the floor (where ground effect shows).

    Returns
    -------
    list of Leg
    """
    legs: list[Leg] = []
    h = float(rng.uniform(2.0, 6.0))
    legs.append(Leg((0.0, 0.0, 0.0), 1.5))
    legs.append(Leg((0.0, 0.0, -h), float(rng.uniform(3.0, 5.0))))
    legs.append(Leg((0.0, 0.0, -h), float(rng.uniform(3.0, 6.0))))
    x = y = yaw = 0.0
    for _ in range(int(rng.integers(4, 7))):
        kind = rng.choice(["leg", "hover", "climb"], p=[0.6, 0.2, 0.2])
        if kind == "leg":
            dist = float(rng.uniform(6.0, 25.0))
            heading = float(rng.uniform(-np.pi, np.pi))
            speed = float(rng.uniform(5.0, 9.0) if aggressive else rng.uniform(1.5, 5.0))
            x += dist * np.cos(heading)
            y += dist * np.sin(heading)
            if rng.random() < 0.5:
                yaw = float(rng.uniform(-np.pi, np.pi))
            legs.append(Leg((x, y, -h), max(1.5, 1.875 * dist / speed), yaw))
            legs.append(Leg((x, y, -h), float(rng.uniform(1.0, 3.0)), yaw))
        elif kind == "hover":
            legs.append(Leg((x, y, -h), float(rng.uniform(3.0, 6.0)), yaw))
        else:
            h = float(rng.uniform(1.5, 8.0))
            legs.append(Leg((x, y, -h), float(rng.uniform(2.0, 4.0) if aggressive else 5.0), yaw))
    if low_hover:
        legs.append(Leg((x, y, -float(rng.uniform(0.25, 0.6))), 5.0, yaw))
        legs.append(Leg(legs[-1].target_ned_m, float(rng.uniform(5.0, 8.0)), yaw))
    legs.append(Leg((x, y, 0.05), 5.0, yaw))
    legs.append(Leg((x, y, 0.05), 2.0, yaw))
    return legs


#: Logged columns of :class:`MultirotorFlight` in the kernel's order.
LOG_COLUMNS = (
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "q0",
    "q1",
    "q2",
    "q3",
    "p",
    "q",
    "r",
    "ax",
    "ay",
    "az",
    "height",
    "roll_sp",
    "pitch_sp",
    "yaw_sp",
    "voltage",
    "armed",
)
#: Noise standard deviation of each logged column (same order) [column units].
LOG_NOISE = (
    *(0.005,) * 3,
    *(0.03,) * 3,
    *(0.0,) * 4,
    *(0.01,) * 3,
    *(0.25,) * 3,
    0.005,
    *(0.0,) * 3,
    0.02,
    0.0,
)


def simulate_multirotor(
    params: MultirotorParams,
    plan: list[Leg],
    effects: MultirotorEffects = MultirotorEffects(),
    seed: int = 0,
    log_hz: float = 100.0,
    dt_s: float = 0.005,
) -> MultirotorFlight:
    """Fly a plan and return what a flight log would hold.

    Parameters
    ----------
    params : MultirotorParams
        The airframe (its healthy spread and centre-of-mass offset included).
    plan : list of Leg
        Position targets; the first leg is the ground idle before take-off.
    effects : MultirotorEffects
        Left-out effects (all absent by default).
    seed : int
        Sensor noise and the controller's model error.
    log_hz : float
        Logging rate [Hz] (``1 / dt_s`` a multiple of it).
    dt_s : float
        Integration and control step [s].

    Returns
    -------
    MultirotorFlight
    """
    rng = np.random.default_rng(seed)
    M = params.n_motors
    xy, spin = frame_geometry(params.frame, params.arm_m)
    B = moment_matrix(xy - np.asarray(params.com_offset_m), spin, params.cq_m)
    # The controller's own model: PX4-like normalised mixer and a hover-thrust guess.
    Bn = np.vstack([-xy[:, 1] / params.arm_m, xy[:, 0] / params.arm_m, spin, np.ones(M)])
    ctrl = np.array(
        [
            params.hover_command**2 * rng.uniform(0.95, 1.05),
            params.thrust_max_n * params.arm_m,
            params.thrust_max_n * params.cq_m,
            *(params.inertia_kgm2 * rng.uniform(0.9, 1.1, 3)),
        ]
    )
    eta = np.asarray(params.motor_spread or (1.0,) * M, float)
    durations = np.array([leg.duration_s for leg in plan])
    targets = np.array([leg.target_ned_m for leg in plan], float)
    yaws = np.array([leg.yaw_rad for leg in plan], float)
    every = round(1.0 / (log_hz * dt_s))
    n_steps = round(durations.sum() / dt_s)
    noise = rng.normal(size=(n_steps // every + 1, len(LOG_COLUMNS))) * np.array(LOG_NOISE)
    fx = effects
    eff = np.array(
        [
            fx.weak_motor,
            fx.weak_loss,
            fx.weak_from_s,
            fx.battery_sag,
            fx.mass_scale,
            fx.ground_effect_k,
            fx.rotor_radius_m,
            fx.drag_per_s,
        ],
        float,
    )
    plant = np.array(
        [
            params.mass_kg,
            *params.inertia_kgm2,
            params.thrust_max_n,
            params.motor_tau_s,
            params.voltage_v,
            params.hover_command,
        ]
    )
    log_t, log_u, log, lost = _fly(
        plant, B, eta, np.linalg.pinv(Bn), ctrl, durations, targets, yaws, eff, noise, dt_s, every
    )
    return MultirotorFlight(
        t_s=log_t,
        motor_command=log_u,
        columns={k: log[:, i] for i, k in enumerate(LOG_COLUMNS)},
        params=params,
        effects=effects,
        lost_control_s=None if lost < 0 else float(lost),
    )


@njit(cache=True)
def _quat_rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[0], q[1], q[2], q[3]
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)
    return R


@njit(cache=True)
def _min_jerk(s: float) -> tuple[float, float, float]:
    s = min(max(s, 0.0), 1.0)
    return (
        10 * s**3 - 15 * s**4 + 6 * s**5,
        30 * s**2 - 60 * s**3 + 30 * s**4,
        60 * s - 180 * s**2 + 120 * s**3,
    )


@njit(cache=True)
def _fly(plant, B, eta0, mixer, ctrl, durations, targets, yaws, eff, noise, dt_s, every):
    mass = plant[0] * eff[4]
    inertia = plant[1:4] * eff[4]
    tmax, tau_m, v0, u_hover = plant[4], plant[5], plant[6], plant[7]
    hover_frac, moment_scale, yaw_scale = ctrl[0], ctrl[1], ctrl[2]
    inertia_est = ctrl[3:6]
    weak = int(eff[0])
    weak_loss, weak_from, sag, ge_k, radius, drag = eff[1], eff[2], eff[3], eff[5], eff[6], eff[7]
    M = B.shape[1]
    n_leg = len(durations)
    ends = np.cumsum(durations)
    n_steps = int(ends[-1] / dt_s + 0.5)
    rows = noise.shape[0]
    log_t = np.zeros(rows)
    log_u = np.zeros((rows, M))
    log = np.zeros((rows, noise.shape[1]))
    pos = np.zeros(3)
    vel = np.zeros(3)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    rate = np.zeros(3)
    n_rot = np.zeros(M)
    vi = np.zeros(3)
    ri = np.zeros(3)
    u = np.zeros(M)
    euler_sp = np.zeros(3)
    energy = 0.0
    lost = -1.0
    on_ground = True
    k_log = 0
    gains_att = np.array([6.5, 6.5, 2.8])
    rate_max = np.array([3.5, 3.5, 1.2])
    gains_rate = np.array([18.0, 18.0, 8.0])
    gains_rate_i = np.array([8.0, 8.0, 3.0])
    gains_vel_i = np.array([0.6, 0.6, 1.5])
    for k in range(n_steps + 1):
        t = k * dt_s
        seg = 0
        while seg < n_leg - 1 and t >= ends[seg]:
            seg += 1
        start = ends[seg] - durations[seg]
        a_ref = targets[seg - 1] if seg > 0 else targets[0]
        b_ref = targets[seg]
        sp, sv, sa = _min_jerk((t - start) / durations[seg])
        p_sp = a_ref + (b_ref - a_ref) * sp
        v_ff = (b_ref - a_ref) * sv / durations[seg]
        a_ff = (b_ref - a_ref) * sa / durations[seg] ** 2
        yaw_sp = yaws[seg]
        armed = seg > 0 or t - start > 0.3 * durations[seg]
        R = _quat_rot(q)
        landed = seg == n_leg - 1 and pos[2] > -0.08
        if armed and not landed:
            v_sp = 1.2 * (p_sp - pos) + v_ff
            hs = np.sqrt(v_sp[0] ** 2 + v_sp[1] ** 2)
            if hs > 10.0:
                v_sp[:2] *= 10.0 / hs
            v_sp[2] = min(max(v_sp[2], -3.0), 2.0)
            ev = v_sp - vel
            if not on_ground:
                vi += ev * dt_s
            f = 3.0 * ev + gains_vel_i * vi + a_ff
            f[2] = min(f[2] - 9.80665, -0.3 * 9.80665)
            # Tilt limit (35 deg): keep the vertical part, shorten the horizontal one.
            horiz = np.sqrt(f[0] ** 2 + f[1] ** 2)
            max_h = -f[2] * 0.7
            if horiz > max_h:
                f[:2] *= max_h / horiz
            fn = np.sqrt(np.sum(f**2))
            zb = -f / fn
            xc = np.array([np.cos(yaw_sp), np.sin(yaw_sp), 0.0])
            yb = np.cross(zb, xc)
            yb /= np.sqrt(np.sum(yb**2))
            xb = np.cross(yb, zb)
            R_sp = np.empty((3, 3))
            R_sp[:, 0] = xb
            R_sp[:, 1] = yb
            R_sp[:, 2] = zb
            E = R_sp.T @ R
            err = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
            rate_sp = np.minimum(np.maximum(-gains_att * err, -rate_max), rate_max)
            er = rate_sp - rate
            if not on_ground:
                ri += er * dt_s
            torque = inertia_est * (gains_rate * er + gains_rate_i * ri)
            m4 = np.empty(4)
            m4[0] = torque[0] / moment_scale
            m4[1] = torque[1] / moment_scale
            m4[2] = 0.0
            m4[3] = M * fn / 9.80665 * hover_frac
            phi = mixer @ m4
            # PX4's priorities: roll and pitch first (the collective shifts to fit them),
            # then as much of the yaw demand as still fits.
            if phi.max() > 1.0:
                phi -= phi.max() - 1.0
            if phi.min() < 0.01:
                phi += min(0.01 - phi.min(), 1.0 - phi.max())
            phi_yaw = mixer[:, 2] * (torque[2] / yaw_scale)
            scale = 1.0
            for i in range(M):
                if phi[i] + phi_yaw[i] > 1.0 and phi_yaw[i] > 0.0:
                    scale = min(scale, max(0.0, (1.0 - phi[i]) / phi_yaw[i]))
                if phi[i] + phi_yaw[i] < 0.01 and phi_yaw[i] < 0.0:
                    scale = min(scale, max(0.0, (0.01 - phi[i]) / phi_yaw[i]))
            phi += scale * phi_yaw
            u = np.minimum(np.maximum(np.sqrt(np.maximum(phi, 0.0)), 0.1), 1.0)
            euler_sp[0] = np.arctan2(R_sp[2, 1], R_sp[2, 2])
            euler_sp[1] = -np.arcsin(min(max(R_sp[2, 0], -1.0), 1.0))
            euler_sp[2] = yaw_sp
        elif armed:
            u[:] = 0.1
        else:
            u[:] = 0.0
            vi[:] = 0.0
            ri[:] = 0.0

        volt = v0 * (1.0 - sag * energy / 60.0)
        n_rot += (u * volt / v0 - n_rot) * (dt_s / tau_m)
        eta = eta0.copy()
        if weak > 0 and t >= weak_from:
            eta[weak - 1] *= 1.0 - weak_loss
        ge = 1.0
        if ge_k > 0.0:
            x_ge = radius / (4.0 * max(-pos[2], radius / 2))
            ge = 1.0 / (1.0 - ge_k * x_ge**2)
        thrust = eta * tmax * n_rot**2 * ge
        energy += np.mean(n_rot**3) / u_hover**3 * dt_s
        v_body = R.T @ vel
        acc_body = np.zeros(3)
        acc_body[0] = -drag * v_body[0]
        acc_body[1] = -drag * v_body[1]
        acc_body[2] = -np.sum(thrust) / mass
        acc_ned = R @ acc_body
        acc_ned[2] += 9.80665
        if on_ground and (acc_ned[2] >= 0.0 or not armed):
            vel[:] = 0.0
            rate[:] = 0.0
            yaw = np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
            q[0], q[1], q[2], q[3] = np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)
            pos[2] = 0.0
            acc_body[:] = 0.0
            acc_body[2] = -9.80665
        else:
            on_ground = False
            tau = B @ thrust - 0.02 * inertia * rate
            rate = rate + dt_s * (tau - np.cross(rate, inertia * rate)) / inertia
            vel = vel + dt_s * acc_ned
            pos = pos + dt_s * vel
            dq = np.array(
                [
                    -q[1] * rate[0] - q[2] * rate[1] - q[3] * rate[2],
                    q[0] * rate[0] + q[2] * rate[2] - q[3] * rate[1],
                    q[0] * rate[1] - q[1] * rate[2] + q[3] * rate[0],
                    q[0] * rate[2] + q[1] * rate[1] - q[2] * rate[0],
                ]
            )
            q = q + 0.5 * dt_s * dq
            q /= np.sqrt(np.sum(q**2))
            if pos[2] >= 0.0:
                pos[2] = 0.0
                on_ground = True
                vel[:] = 0.0
                rate[:] = 0.0
                vi[:] = 0.0
                ri[:] = 0.0
            if lost < 0.0 and R[2, 2] < 0.5:
                lost = t
        if k % every == 0 and k_log < rows:
            log_t[k_log] = t
            log_u[k_log] = u
            row = log[k_log]
            row[0:3] = pos
            row[3:6] = vel
            row[6:10] = q
            row[10:13] = rate
            row[13:16] = acc_body
            row[16] = -pos[2]
            row[17:20] = euler_sp
            row[20] = volt
            row[21] = 1.0 if armed else 0.0
            row += noise[k_log]
            k_log += 1
    return log_t[:k_log], log_u[:k_log], log[:k_log], lost


def random_airframe(rng: np.random.Generator, n_motors: int) -> MultirotorParams:
    """A healthy airframe of ``n_motors``: mass, arm, hover command, lag, spread drawn at random.

    The healthy spread is what real airframes have: per-motor thrust within +-2 % and the
    centre of mass within 1 % of the arm length of the centre.
    """
    arm = float(rng.uniform(0.15, 0.45))
    return MultirotorParams(
        n_motors=n_motors,
        mass_kg=float(rng.uniform(0.8, 6.0)),
        arm_m=arm,
        hover_command=float(rng.uniform(0.4, 0.6)),
        motor_tau_s=float(rng.uniform(0.02, 0.06)),
        cq_m=float(rng.uniform(0.012, 0.02)),
        voltage_v=float(rng.choice([11.1, 14.8, 22.2])),
        motor_spread=tuple(float(x) for x in rng.uniform(0.98, 1.02, n_motors)),
        com_offset_m=tuple(float(x) for x in rng.uniform(-0.01, 0.01, 2) * arm),
    )
