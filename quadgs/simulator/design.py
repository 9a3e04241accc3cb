"""Trim, linearization, discretization and LQR of the nominal vehicle (thesis ch. 6, 8, 10).

Everything here derives from :mod:`quadgs.simulator.params`; nothing restates a model number.
The state is the thesis's 12-vector ``X = [V, Omega, P, Theta]`` =
``(u, v, w, p, q, r, x, y, z, phi, theta, psi)`` (body velocity and rates, NED position,
Euler angles), the input the four PWM widths [us] around their trim values, the output the
9-vector ``Y = [a, g, N]`` (accelerometer, gyroscope, compass, body axes).

The 8-state model of eq 10.1 keeps ``(w, p, q, r, z, phi, theta, psi)``: that is the
firmware's error vector ``e = (W, p, q, r, h_ref - h, phi - phi_ref, theta - theta_ref, psi)``
exactly (``z - z_ref = h_ref - h`` in NED), and the firmware's ``servo = base - K e`` is the
state feedback ``u = -K x``, so the gains of :func:`lqrd` compare with
``FirmwareParams.gains`` entry by entry, with no reordering or sign change.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from quadgs.errors import QuadgsError
from quadgs.simulator.params import MOTOR_COUNT, NOMINAL, VehicleParams

#: Names of the 12 states, in the thesis's order (6.1).
STATE_NAMES = ("u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi")
#: Names of the 9 outputs of eq 6.7 / 6.8: accelerometer, gyroscope, compass (body axes).
OUTPUT_NAMES = ("ax", "ay", "az", "gx", "gy", "gz", "Nx", "Ny", "Nz")
#: Indices of the 8 states of eq 10.1 (W, P, Q, R, Z, phi, theta, psi) in the 12-state vector.
STATES_8 = (2, 3, 4, 5, 8, 9, 10, 11)

#: LQR weights of eq 8.5 (12-state continuous controller, table 8.1).
Q_EQ_8_5 = (5.0, 5.0, 2.0, 100.0, 100.0, 50.0, 4.0, 4.0, 10.0, 150.0, 150.0, 60.0)
R_EQ_8_5 = (0.01, 0.01, 0.01, 0.01)
#: LQR weights of eq 10.2 (8-state controller with ideal sensors).
Q_EQ_10_2 = (10.0, 100.0, 100.0, 50.0, 10.0, 150.0, 150.0, 60.0)
#: LQR weights of eq 10.3 (8-state controller re-tuned for the EKF: the firmware's gains).
Q_EQ_10_3 = (60.0, 5.0, 5.0, 20.0, 100.0, 10.0, 10.0, 30.0)
R_EQ_10_3 = (0.01, 0.01, 0.01, 0.01)
#: Eq 8.5 with the u and v weights at 1 instead of the printed 5: this reproduces table 8.1's
#: slow poles (-0.75 +- 0.90j twice, -1.41 twice), so the table was most likely computed
#: with it; reported beside the printed weights, never used for the checks.
Q_TABLE_8_1_VARIANT = (1.0, 1.0, *Q_EQ_8_5[2:])


class DesignError(QuadgsError, ValueError):
    """A design function was asked for something it does not model."""


#: Relative step of the central differences of :func:`numerical_jacobians`.
_FD_STEP = 1e-6


@dataclass(frozen=True)
class Trim:
    """The hover trim of table 6.1 (eq 6.4 to 6.6).

    Attributes
    ----------
    omega0_radps : float
        Hover rotor speed [rad/s], the same for every motor (eq 6.4).
    pwm0_us : tuple of float
        Linearization point PWM0_i [us]: where each static curve reaches omega0.
    gain_radps_per_us : tuple of float
        Static gain k_i [(rad/s)/us]: slope of each curve at PWM0_i.
    pwm_deq_us : tuple of float
        Equivalent dead zone [us], ``PWM0 - omega0 / k`` (eq 6.6).
    """

    omega0_radps: float
    pwm0_us: tuple[float, ...]
    gain_radps_per_us: tuple[float, ...]
    pwm_deq_us: tuple[float, ...]

    def omega_linear_radps(self, pwm_us: np.ndarray) -> np.ndarray:
        """Rotor speeds [rad/s] of the linear motor model of eq 6.6 at ``pwm_us`` [us] (4,)."""
        return np.asarray(self.gain_radps_per_us) * (
            np.asarray(pwm_us, dtype=float) - np.asarray(self.pwm_deq_us)
        )


def trim(params: VehicleParams = NOMINAL) -> Trim:
    """Hover trim of every motor from its static curve (table 6.1).

    Parameters
    ----------
    params : VehicleParams
        The vehicle.

    Returns
    -------
    Trim
        omega0 [rad/s], PWM0 [us], static gain [(rad/s)/us] and equivalent dead zone [us].
    """
    motor = params.motor
    omega0 = params.hover_omega_radps
    pwm0, gain, deq = [], [], []
    for i in range(MOTOR_COUNT):
        a, b = motor.curve_a[i], motor.curve_b[i]
        u_vertex = min(-b / (2.0 * a), float(motor.pwm_max_us))
        u_low = float(motor.dead_zone_us[i])
        u0 = scipy.optimize.brentq(
            lambda u, i=i: float(motor.omega_ss_radps(u, i)) - omega0, u_low, u_vertex, xtol=1e-10
        )
        k = 2.0 * a * u0 + b
        pwm0.append(float(u0))
        gain.append(float(k))
        deq.append(float(u0 - omega0 / k))
    return Trim(omega0, tuple(pwm0), tuple(gain), tuple(deq))


def rotation_body_to_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """R (3, 3), body to NED, yaw applied first: ``Rz(psi) Ry(theta) Rx(phi)``."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
            [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
            [-st, sf * ct, cf * ct],
        ]
    )


def _forces_moments(omega_radps: np.ndarray, params: VehicleParams) -> tuple[float, np.ndarray]:
    """Total thrust [N] and body moments [N m] of MODEL.md's rigid body at rotor speeds."""
    thrust_N = params.rotor.thrust_coeff_N_per_radps2 * np.asarray(omega_radps) ** 2
    d = params.body.arm_m
    moments = np.array(
        [
            (thrust_N[1] - thrust_N[3]) * d,
            (thrust_N[0] - thrust_N[2]) * d,
            params.rotor.yaw_arm_m * (thrust_N[0] - thrust_N[1] + thrust_N[2] - thrust_N[3]),
        ]
    )
    return float(thrust_N.sum()), moments


def euler_state_derivative(
    state: np.ndarray, omega_radps: np.ndarray, params: VehicleParams = NOMINAL
) -> np.ndarray:
    """dX/dt of the free-flying rigid body in the Euler-angle state of chapter 6.

    The same equations as MODEL.md's quaternion body (no ground contact, no motor lag),
    written with the Euler-rate kinematics the linearization of eq 6.7 starts from.

    Parameters
    ----------
    state : ndarray, shape (12,)
        ``(u, v, w [m/s], p, q, r [rad/s], x, y, z [m], phi, theta, psi [rad])``.
    omega_radps : ndarray, shape (4,)
        Rotor speeds [rad/s].
    params : VehicleParams
        The vehicle.

    Returns
    -------
    ndarray, shape (12,)
        The time derivative of ``state`` [SI units per second].
    """
    vel, rates = state[0:3], state[3:6]
    phi, theta, psi = state[9:12]
    m, g0 = params.body.mass_kg, params.body.gravity_mps2
    inertia = np.asarray(params.body.inertia_kgm2)
    thrust_N, moments = _forces_moments(omega_radps, params)
    gravity_body = g0 * np.array(
        [-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)]
    )
    dvel = np.array([0.0, 0.0, -thrust_N / m]) + gravity_body - np.cross(rates, vel)
    drates = (moments - np.cross(rates, inertia * rates)) / inertia
    dpos = rotation_body_to_ned(phi, theta, psi) @ vel
    p, q, r = rates
    sf, cf = math.sin(phi), math.cos(phi)
    tt, ct = math.tan(theta), math.cos(theta)
    deuler = np.array([p + (sf * q + cf * r) * tt, cf * q - sf * r, (sf * q + cf * r) / ct])
    return np.concatenate([dvel, drates, dpos, deuler])


def sensor_output(
    state: np.ndarray,
    omega_radps: np.ndarray,
    params: VehicleParams = NOMINAL,
    accelerometer: str = "gravity",
) -> np.ndarray:
    """The 9 noise-free sensor outputs ``Y = [a, g, N]`` of chapter 6 (eq 6.7 / 6.8).

    Parameters
    ----------
    state : ndarray, shape (12,)
        The Euler-angle state (see :func:`euler_state_derivative`).
    omega_radps : ndarray, shape (4,)
        Rotor speeds [rad/s].
    params : VehicleParams
        The vehicle.
    accelerometer : {"gravity", "forces"}
        ``gravity``: the projection of gravity (eq 4.13, MODEL.md's nominal, eq 6.8);
        ``forces``: the thrust's specific force (eq 4.11, eq 6.7). Both read with the
        firmware's sign (``+g`` on z at rest) and subtract the IMU's lever-arm acceleration.

    Returns
    -------
    ndarray, shape (9,)
        ``(ax, ay, az [m/s^2], gx, gy, gz [rad/s], Nx, Ny, Nz)``: the compass is the north
        vector seen in the craft's plane (2 axes, so ``Nz = 0``).
    """
    rates = state[3:6]
    phi, theta, psi = state[9:12]
    r_imu = np.asarray(params.sensors.imu_position_m)
    deriv = euler_state_derivative(state, omega_radps, params)
    lever = np.cross(deriv[3:6], r_imu) + np.cross(rates, np.cross(rates, r_imu))
    if accelerometer == "gravity":
        g0 = params.body.gravity_mps2
        accel = g0 * np.array(
            [-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)]
        )
    elif accelerometer == "forces":
        thrust_N, _ = _forces_moments(omega_radps, params)
        accel = np.array([0.0, 0.0, thrust_N / params.body.mass_kg])
    else:
        raise DesignError(f"accelerometer must be 'gravity' or 'forces', not {accelerometer!r}")
    north_body = rotation_body_to_ned(phi, theta, psi).T @ np.array([1.0, 0.0, 0.0])
    return np.concatenate([accel - lever, rates, [north_body[0], north_body[1], 0.0]])


@dataclass(frozen=True)
class LinearModel:
    """A continuous linear model ``dx = A x + B u``, ``y = C x + D u`` around hover.

    ``u`` is the PWM deviation [us] from the trim, ``x`` the 12-state deviation.
    ``C_forces, D_forces`` are eq 6.7c/d, ``C_gravity, D_gravity`` eq 6.8.
    """

    A: np.ndarray
    B: np.ndarray
    C_forces: np.ndarray
    D_forces: np.ndarray
    C_gravity: np.ndarray
    D_gravity: np.ndarray


def analytic_linearization(
    params: VehicleParams = NOMINAL, hover: Trim | None = None
) -> LinearModel:
    """The Taylor expansion of chapter 6 at hover, written out (eq 6.7, 6.8).

    Parameters
    ----------
    params : VehicleParams
        The vehicle.
    hover : Trim, optional
        The trim (computed from ``params`` if not given).

    Returns
    -------
    LinearModel
        A (12, 12), B (12, 4) [per us], C (9, 12), D (9, 4) of both accelerometer models.
    """
    hover = trim(params) if hover is None else hover
    m, g0 = params.body.mass_kg, params.body.gravity_mps2
    ix, iy, iz = params.body.inertia_kgm2
    d, yaw_arm = params.body.arm_m, params.rotor.yaw_arm_m
    # dF_i/dPWM_i = 2 K_T omega0 k_i: thrust per microsecond at the trim.
    dthrust = (
        2.0
        * params.rotor.thrust_coeff_N_per_radps2
        * hover.omega0_radps
        * np.asarray(hover.gain_radps_per_us)
    )
    A = np.zeros((12, 12))
    A[0, 10] = -g0  # du/dt = -g0 theta
    A[1, 9] = g0  # dv/dt = g0 phi
    A[6:9, 0:3] = np.eye(3)
    A[9:12, 3:6] = np.eye(3)
    B = np.zeros((12, 4))
    B[2] = -dthrust / m
    B[3] = np.array([0.0, 1.0, 0.0, -1.0]) * dthrust * d / ix
    B[4] = np.array([1.0, 0.0, -1.0, 0.0]) * dthrust * d / iy
    B[5] = np.array([1.0, -1.0, 1.0, -1.0]) * dthrust * yaw_arm / iz
    rz = params.sensors.imu_position_m[2]
    # The IMU reads minus its lever-arm acceleration domega/dt x r (r on the z axis).
    d_accel = np.zeros((9, 4))
    d_accel[0] = -rz * B[4]
    d_accel[1] = rz * B[3]
    C_common = np.zeros((9, 12))
    C_common[3:6, 3:6] = np.eye(3)
    C_common[7, 11] = -1.0  # N_y = -sin psi: north drifts to body -y as the nose turns right
    C_gravity = C_common.copy()
    C_gravity[0, 10] = -g0
    C_gravity[1, 9] = g0
    D_forces = d_accel.copy()
    D_forces[2] = dthrust / m
    return LinearModel(A, B, C_common, D_forces, C_gravity, d_accel.copy())


def numerical_jacobians(
    f: Callable[[np.ndarray, np.ndarray], np.ndarray],
    x0: np.ndarray,
    u0: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference Jacobians ``df/dx`` and ``df/du`` of ``f(x, u)`` at ``(x0, u0)``."""
    x0, u0 = np.asarray(x0, dtype=float), np.asarray(u0, dtype=float)
    f0 = np.asarray(f(x0, u0))
    jx = np.zeros((f0.size, x0.size))
    ju = np.zeros((f0.size, u0.size))
    for j in range(x0.size):
        h = _FD_STEP * max(1.0, abs(x0[j]))
        dx = np.zeros_like(x0)
        dx[j] = h
        jx[:, j] = (np.asarray(f(x0 + dx, u0)) - np.asarray(f(x0 - dx, u0))) / (2.0 * h)
    for j in range(u0.size):
        h = _FD_STEP * max(1.0, abs(u0[j]))
        du = np.zeros_like(u0)
        du[j] = h
        ju[:, j] = (np.asarray(f(x0, u0 + du)) - np.asarray(f(x0, u0 - du))) / (2.0 * h)
    return jx, ju


def hover_state(height_m: float = 1.0) -> np.ndarray:
    """The linearization point ``X0`` of 6.3: at rest in the air, ``z = -height_m``."""
    x0 = np.zeros(12)
    x0[8] = -height_m
    return x0


def numerical_linearization(
    params: VehicleParams = NOMINAL, hover: Trim | None = None
) -> LinearModel:
    """The computational linearization of 6.3: finite differences of the nonlinear model.

    The nonlinear model is :func:`euler_state_derivative` and :func:`sensor_output` fed
    through the linear motor map of eq 6.6 (``omega = k (PWM - PWM_deq)``).

    Parameters
    ----------
    params : VehicleParams
        The vehicle.
    hover : Trim, optional
        The trim (computed from ``params`` if not given).

    Returns
    -------
    LinearModel
        The same matrices as :func:`analytic_linearization`, by differentiation.
    """
    hover = trim(params) if hover is None else hover
    x0, u0 = hover_state(), np.asarray(hover.pwm0_us)

    def dyn(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return euler_state_derivative(x, hover.omega_linear_radps(u), params)

    def out(kind: str) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        return lambda x, u: sensor_output(x, hover.omega_linear_radps(u), params, kind)

    A, B = numerical_jacobians(dyn, x0, u0)
    C_f, D_f = numerical_jacobians(out("forces"), x0, u0)
    C_g, D_g = numerical_jacobians(out("gravity"), x0, u0)
    return LinearModel(A, B, C_f, D_f, C_g, D_g)


def euler_to_quaternion(phi: float, theta: float, psi: float) -> np.ndarray:
    """Unit quaternion body -> NED, scalar first, of roll-pitch-yaw angles [rad] (yaw first)."""
    cf, sf = math.cos(phi / 2), math.sin(phi / 2)
    ct, st = math.cos(theta / 2), math.sin(theta / 2)
    cp, sp = math.cos(psi / 2), math.sin(psi / 2)
    return np.array(
        [
            cf * ct * cp + sf * st * sp,
            sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp,
        ]
    )


def quaternion_to_euler(quat: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw [rad] of a quaternion body -> NED, scalar first (need not be unit)."""
    qw, qx, qy, qz = quat
    n = qw * qw + qx * qx + qy * qy + qz * qz
    phi = math.atan2(2.0 * (qw * qx + qy * qz), n - 2.0 * (qx * qx + qy * qy))
    theta = math.asin(min(1.0, max(-1.0, 2.0 * (qw * qy - qz * qx) / n)))
    psi = math.atan2(2.0 * (qw * qz + qx * qy), n - 2.0 * (qy * qy + qz * qz))
    return np.array([phi, theta, psi])


def plant_euler_derivative(
    state: np.ndarray, omega_radps: np.ndarray, params: VehicleParams = NOMINAL
) -> np.ndarray:
    """dX/dt of the Euler-angle state computed by the simulator's own quaternion plant.

    The state is mapped to :mod:`quadgs.simulator.plant`'s quaternion state, its kernel
    (``rigid_body_derivative``, free flight) gives the derivative, and the Euler rates
    follow from the quaternion's rate by the chain rule (a central difference along it),
    so nothing of the plant's kinematics is re-derived here.

    Parameters
    ----------
    state : ndarray, shape (12,)
        The Euler-angle state (see :func:`euler_state_derivative`).
    omega_radps : ndarray, shape (4,)
        Rotor speeds [rad/s].
    params : VehicleParams
        The vehicle.

    Returns
    -------
    ndarray, shape (12,)
        The time derivative of ``state``.
    """
    from quadgs.simulator.plant import rigid_body_derivative

    quat = euler_to_quaternion(*state[9:12])
    rigid = np.concatenate([state[6:9], state[0:3], quat, state[3:6]])
    d = rigid_body_derivative(rigid, np.asarray(omega_radps, dtype=float), params)
    dquat = d[6:10]
    h = 1e-6
    deuler = (quaternion_to_euler(quat + h * dquat) - quaternion_to_euler(quat - h * dquat)) / (
        2.0 * h
    )
    return np.concatenate([d[3:6], d[10:13], d[0:3], deuler])


def plant_linearization(
    params: VehicleParams = NOMINAL, hover: Trim | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A (12, 12) and B (12, 4) [per us] by finite differences of the simulator's plant.

    The check that the design model and the simulated vehicle are the same body: the
    result must equal :func:`analytic_linearization`'s A and B.
    """
    hover = trim(params) if hover is None else hover
    return numerical_jacobians(
        lambda x, u: plant_euler_derivative(x, hover.omega_linear_radps(u), params),
        hover_state(),
        np.asarray(hover.pwm0_us),
    )


def zoh(A: np.ndarray, B: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization (eq 6.11), by one matrix exponential.

    ``A_d = e^{A T}``, ``B_d = int_0^T e^{A s} ds B``: eq 6.11b's ``A^-1 (A_d - I) B``
    without inverting A (which is singular here: all twelve poles sit at the origin).

    Parameters
    ----------
    A, B : ndarray
        Continuous matrices (n, n) and (n, m).
    period_s : float
        Sampling period T [s].

    Returns
    -------
    (ndarray, ndarray)
        ``A_d`` (n, n) and ``B_d`` (n, m).
    """
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    phi = scipy.linalg.expm(block * period_s)
    return phi[:n, :n], phi[:n, n:]


def lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Continuous LQR gain K (m, n) of ``u = -K x`` minimising ``int x'Qx + u'Ru dt``."""
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def dlqr(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    N: np.ndarray | None = None,
) -> np.ndarray:
    """Discrete LQR gain K of ``u_k = -K x_k`` for ``sum x'Qx + u'Ru + 2 x'N u``."""
    N = np.zeros(Bd.shape) if N is None else N
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R, s=N)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad + N.T)


@dataclass(frozen=True)
class DiscreteCost:
    """The continuous cost sampled over one period: ``x_k'Qd x_k + u_k'Rd u_k + 2 x_k'Nd u_k``."""

    Ad: np.ndarray
    Bd: np.ndarray
    Qd: np.ndarray
    Rd: np.ndarray
    Nd: np.ndarray


def discretize_cost(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, period_s: float
) -> DiscreteCost:
    """The discrete equivalent of ``int x'Qx + u'Ru dt`` under a zero-order hold.

    This is what Matlab's ``lqrd`` does: with ``F = [[A, B], [0, 0]]`` the held input and
    state evolve as ``e^{F t} (x_k, u_k)``, so the cost of one period is
    ``(x_k, u_k)' [int_0^T e^{F't} diag(Q, R) e^{Ft} dt] (x_k, u_k)``; the integral (Van
    Loan's block exponential) holds Qd, Nd and Rd, and couples state and input (Nd != 0).

    Parameters
    ----------
    A, B : ndarray
        Continuous matrices (n, n), (n, m).
    Q, R : ndarray
        Continuous weights (n, n), (m, m).
    period_s : float
        T [s].

    Returns
    -------
    DiscreteCost
        ZOH model and the sampled weights.
    """
    n, m = B.shape
    k = n + m
    F = np.zeros((k, k))
    F[:n, :n], F[:n, n:] = A, B
    W = scipy.linalg.block_diag(Q, R)
    van_loan = np.zeros((2 * k, 2 * k))
    van_loan[:k, :k] = -F.T
    van_loan[:k, k:] = W
    van_loan[k:, k:] = F
    E = scipy.linalg.expm(van_loan * period_s)
    phi = E[k:, k:]
    cost = phi.T @ E[:k, k:]
    cost = 0.5 * (cost + cost.T)
    return DiscreteCost(phi[:n, :n], phi[:n, n:], cost[:n, :n], cost[n:, n:], cost[:n, n:])


def lqrd(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, period_s: float) -> np.ndarray:
    """Matlab's ``lqrd``: the discrete gain that minimises the continuous cost under a ZOH."""
    c = discretize_cost(A, B, Q, R, period_s)
    return dlqr(c.Ad, c.Bd, c.Qd, c.Rd, c.Nd)


def observable_states(A: np.ndarray, C: np.ndarray, tol: float = 1e-9) -> tuple[int, list[int]]:
    """Rank of the observability matrix and which single states it can see.

    A state ``i`` counts as observable when its unit vector lies in the row space of
    ``[C; CA; ...; CA^(n-1)]`` (its projection onto that space has norm 1).

    Returns
    -------
    (int, list of int)
        The rank and the indices of the individually observable states.
    """
    n = A.shape[0]
    blocks, M = [], C.copy()
    for _ in range(n):
        blocks.append(M)
        M = M @ A
    obs = np.vstack(blocks)
    _, s, vt = np.linalg.svd(obs)
    rank = int((s > tol * max(1.0, s[0])).sum())
    basis = vt[:rank]
    seen = [i for i in range(n) if abs(np.linalg.norm(basis[:, i]) - 1.0) < 1e-6]
    return rank, seen


def controllability_rank(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> int:
    """Rank of ``[B, AB, ..., A^(n-1) B]`` (n means fully controllable)."""
    n = A.shape[0]
    blocks, M = [], B.copy()
    for _ in range(n):
        blocks.append(M)
        M = A @ M
    ctrb = np.hstack(blocks)
    s = np.linalg.svd(ctrb, compute_uv=False)
    return int((s > tol * max(1.0, s[0])).sum())


def firmware_error(
    state: np.ndarray, height_ref_m: float, phi_ref_rad: float = 0.0, theta_ref_rad: float = 0.0
) -> np.ndarray:
    """The firmware's error vector of A.4 for a 12-state ``state``.

    ``e = (W, p, q, r, h_ref - h, phi - phi_ref, theta - theta_ref, psi)`` with W the NED
    vertical speed (positive down) and ``h = -z``: it is the 8-state deviation of eq 10.1
    from its reference, so ``servo = base - K e`` is ``u = -K (x - x_ref)``.

    Parameters
    ----------
    state : ndarray (12,)
        The Euler-angle state.
    height_ref_m : float
        h_ref [m].
    phi_ref_rad, theta_ref_rad : float
        Attitude setpoints [rad].

    Returns
    -------
    ndarray (8,)
        e, in the firmware's order and signs.
    """
    w, p, q, r = state[2], state[3], state[4], state[5]
    height_m = -state[8]
    phi, theta, psi = state[9], state[10], state[11]
    return np.array(
        [w, p, q, r, height_ref_m - height_m, phi - phi_ref_rad, theta - theta_ref_rad, psi]
    )


def reduce_to_8(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 8-state model of eq 10.1: the rows and columns of (W, P, Q, R, Z, phi, theta, psi)."""
    idx = np.array(STATES_8)
    return A[np.ix_(idx, idx)], B[idx]


@dataclass(frozen=True)
class Design:
    """Everything ``quadgs design`` computes for one vehicle.

    Attributes
    ----------
    trim : Trim
        Table 6.1.
    analytic, numerical : LinearModel
        Eq 6.7 / 6.8 by Taylor expansion and by finite differences.
    plant_A, plant_B : ndarray
        A and B by finite differences of the simulator's quaternion plant.
    K12 : ndarray (4, 12)
        Continuous 12-state LQR of eq 8.5.
    poles12 : ndarray (12,) complex
        Eigenvalues of ``A - B K12`` (table 8.1) [rad/s].
    A8, B8 : ndarray
        Eq 10.1.
    Ad8, Bd8 : ndarray
        Their ZOH discretization over T (eq 6.11).
    K8_lqrd : ndarray (4, 8)
        ``lqrd`` of eq 10.1 / 10.3: the firmware's gains (A.4).
    K8_dlqr : ndarray (4, 8)
        A plain discrete LQR with the same Q, R and no cross term.
    K8_continuous : ndarray (4, 8)
        The continuous 8-state LQR with eq 10.3's weights.
    poles8_lqrd, poles8_dlqr : ndarray (8,) complex
        Discrete closed-loop poles ``eig(Ad - Bd K)``.
    period_s : float
        T [s].
    """

    trim: Trim
    analytic: LinearModel
    numerical: LinearModel
    plant_A: np.ndarray
    plant_B: np.ndarray
    K12: np.ndarray
    poles12: np.ndarray
    A8: np.ndarray
    B8: np.ndarray
    Ad8: np.ndarray
    Bd8: np.ndarray
    K8_lqrd: np.ndarray
    K8_dlqr: np.ndarray
    K8_continuous: np.ndarray
    poles8_lqrd: np.ndarray
    poles8_dlqr: np.ndarray
    period_s: float


def sort_poles(poles: np.ndarray) -> np.ndarray:
    """Poles fastest first (most negative real part), conjugates with positive imag first."""
    poles = np.asarray(poles)
    return poles[np.lexsort((-poles.imag, poles.real))]


def design(params: VehicleParams = NOMINAL) -> Design:
    """Trim, linearize, discretize and compute the thesis's LQR gains for ``params``.

    Parameters
    ----------
    params : VehicleParams
        The vehicle.

    Returns
    -------
    Design
        See :class:`Design`.
    """
    hover = trim(params)
    analytic = analytic_linearization(params, hover)
    numerical = numerical_linearization(params, hover)
    plant_A, plant_B = plant_linearization(params, hover)
    A, B = analytic.A, analytic.B
    K12 = lqr(A, B, np.diag(Q_EQ_8_5), np.diag(R_EQ_8_5))
    poles12 = sort_poles(np.linalg.eigvals(A - B @ K12))
    T = params.firmware.period_s
    A8, B8 = reduce_to_8(A, B)
    Q8, R8 = np.diag(Q_EQ_10_3), np.diag(R_EQ_10_3)
    Ad8, Bd8 = zoh(A8, B8, T)
    K_lqrd = lqrd(A8, B8, Q8, R8, T)
    K_dlqr = dlqr(Ad8, Bd8, Q8, R8)
    K_cont = lqr(A8, B8, Q8, R8)
    return Design(
        trim=hover,
        analytic=analytic,
        numerical=numerical,
        plant_A=plant_A,
        plant_B=plant_B,
        K12=K12,
        poles12=poles12,
        A8=A8,
        B8=B8,
        Ad8=Ad8,
        Bd8=Bd8,
        K8_lqrd=K_lqrd,
        K8_dlqr=K_dlqr,
        K8_continuous=K_cont,
        poles8_lqrd=np.linalg.eigvals(Ad8 - Bd8 @ K_lqrd),
        poles8_dlqr=np.linalg.eigvals(Ad8 - Bd8 @ K_dlqr),
        period_s=T,
    )


def match_poles(project: np.ndarray, thesis: np.ndarray) -> np.ndarray:
    """``project``'s poles reordered so that the i-th is the one nearest the i-th of ``thesis``.

    A one-to-one assignment minimising the total distance in the complex plane, so that a
    table printed in another order compares pole with pole.
    """
    cost = np.abs(np.asarray(project)[None, :] - np.asarray(thesis)[:, None])
    _, cols = scipy.optimize.linear_sum_assignment(cost)
    return np.asarray(project)[cols]


def variant_poles(params: VehicleParams, q: tuple[float, ...]) -> np.ndarray:
    """Table-8.1 poles [rad/s] of the 12-state LQR with weights ``q`` (R of eq 8.5)."""
    lin = analytic_linearization(params)
    K = lqr(lin.A, lin.B, np.diag(q), np.diag(R_EQ_8_5))
    return sort_poles(np.linalg.eigvals(lin.A - lin.B @ K))
