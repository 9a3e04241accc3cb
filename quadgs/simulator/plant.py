"""The plant: quaternion rigid body, feet on the floor, motors and propellers (MODEL.md).

Everything here is a numba kernel over two flat ``float64`` arrays, so that the batch loop,
the live vehicle and the design tools integrate the same equations (one source of truth):

State ``x`` (``STATE_SIZE`` = 18), in this order:

==========  ======  ==========================================================
slice       size    meaning
==========  ======  ==========================================================
``X_POS``   3       position of the centre of mass, NED [m] (height h = -z)
``X_VEL``   3       velocity, body FRD axes (u, v, w) [m/s]
``X_QUAT``  4       attitude quaternion body -> NED, scalar first (w, x, y, z)
``X_RATE``  3       body rates (p, q, r) [rad/s]
``X_ROTOR`` 4       rotor speeds omega_1..omega_4 [rad/s] (M1 front, M2 left, M3 back, M4 right)
``X_CHARGE`` 1      charge drawn, in hover-seconds (only the ``battery_sag`` effect reads it)
==========  ======  ==========================================================

Model vector ``model`` (``MODEL_SIZE``): every number the kernels read, built once from a
:class:`~simulator.params.VehicleParams` and the effects by :func:`simulator.effects.build_model`
(the nominal model is the vector with every effect at its neutral value). Its layout is the
``M_*`` indices below; the sensors' part of it is read by :mod:`quadgs.simulator.sensors`.

Geometry points (rotors, feet, IMU) are stored relative to the centre of mass, so that a
centre-of-mass offset is one subtraction when the vector is built.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadgs.simulator.params import MOTOR_COUNT, NOMINAL, VehicleParams

# --- state layout --------------------------------------------------------------------------
X_POS = 0
X_VEL = 3
X_QUAT = 6
X_RATE = 10
X_ROTOR = 13
X_CHARGE = 17
STATE_SIZE = 18
#: Length of the rigid-body part of the state (position, velocity, quaternion, rates).
RIGID_SIZE = 13


# --- model vector layout ---------------------------------------------------------------------
def _layout(fields: list[tuple[str, int]]) -> dict[str, int]:
    offsets, at = {}, 0
    for name, size in fields:
        offsets[name] = at
        at += size
    offsets["_size"] = at
    return offsets


_L = _layout(
    [
        ("mass", 1),
        ("inertia", 3),
        ("gravity", 1),
        ("kt", 1),
        ("yaw_arm", 1),  # K = K_M / K_T [m]
        ("rotor_radius", 1),
        ("spin", 4),  # +1: reaction torque +K T on body z (M1, M3), -1 (M2, M4)
        ("rotor_pos", 12),  # 4 x (x, y, z) body, relative to the centre of mass [m]
        ("tau", 4),  # motor time constants [s]
        ("curve_a", 4),
        ("curve_b", 4),
        ("curve_c", 4),
        ("dead_zone", 4),  # [us]
        ("pwm_min", 1),
        ("pwm_max", 1),
        ("motor_scale", 4),  # motor_gain effect
        ("hover_omega", 1),  # omega0 [rad/s]: unit of the charge state
        ("feet_pos", 12),  # 4 x (x, y, z) body, relative to the centre of mass [m]
        ("k_spring", 1),
        ("k_damp", 1),
        ("friction", 1),
        ("friction_v", 1),
        ("ground_k", 1),  # ground_effect strength (0: none)
        ("ground_max_gain", 1),  # cap of the ground-effect thrust ratio
        ("batt_rate_t", 1),  # battery_sag [1/s]
        ("batt_rate_q", 1),  # battery_sag [1/hover-second of charge]
        ("drag", 1),  # [N s/m] on body x, y
        ("flap", 1),  # blade flapping k_f [N s^2/rad]
        ("latency", 1),  # [s] between a firmware command and the motors
        # sensors (simulator.sensors)
        ("imu_pos", 3),
        ("specific_force", 1),  # 1: the accelerometer reads specific force (eq 4.11)
        ("accel_bias", 3),  # [m/s^2]
        ("gyro_drift", 3),  # [rad/s per s]
        ("gyro_scale", 3),
        ("mag_incl", 1),  # [rad]
        ("soft_iron", 4),  # a, b, c, d [rad]
        ("compass_bias", 1),  # [rad]
        ("range_scale", 1),
        ("range_bias", 1),  # [m]
        ("c_a", 1),
        ("c_g", 1),
        ("accel_rest", 3),  # [counts]
        ("gyro_rest", 1),  # [counts]
        ("accel_sat", 1),
        ("gyro_sat", 1),
        ("adc_max", 1),
        ("gyro_sigma_on", 3),  # [rad/s]
        ("gyro_sigma_off", 3),
        ("accel_sigma_on", 3),  # [m/s^2]
        ("accel_sigma_off", 3),
        ("compass_sigma", 1),  # [rad]
        ("range_sigma", 1),  # [counts]
        ("motors_on", 1),  # [rad/s]
        ("range_num", 1),
        ("range_off_cm", 1),
        ("range_count_off", 1),
        ("range_max", 1),  # [m]
    ]
)

M_MASS = _L["mass"]
M_INERTIA = _L["inertia"]
M_GRAVITY = _L["gravity"]
M_KT = _L["kt"]
M_YAW_ARM = _L["yaw_arm"]
M_ROTOR_RADIUS = _L["rotor_radius"]
M_SPIN = _L["spin"]
M_ROTOR_POS = _L["rotor_pos"]
M_TAU = _L["tau"]
M_CURVE_A = _L["curve_a"]
M_CURVE_B = _L["curve_b"]
M_CURVE_C = _L["curve_c"]
M_DEAD_ZONE = _L["dead_zone"]
M_PWM_MIN = _L["pwm_min"]
M_PWM_MAX = _L["pwm_max"]
M_MOTOR_SCALE = _L["motor_scale"]
M_HOVER_OMEGA = _L["hover_omega"]
M_FEET_POS = _L["feet_pos"]
M_K_SPRING = _L["k_spring"]
M_K_DAMP = _L["k_damp"]
M_FRICTION = _L["friction"]
M_FRICTION_V = _L["friction_v"]
M_GROUND_K = _L["ground_k"]
M_GROUND_MAX_GAIN = _L["ground_max_gain"]
M_BATT_RATE_T = _L["batt_rate_t"]
M_BATT_RATE_Q = _L["batt_rate_q"]
M_DRAG = _L["drag"]
M_FLAP = _L["flap"]
M_LATENCY = _L["latency"]
M_IMU_POS = _L["imu_pos"]
M_SPECIFIC_FORCE = _L["specific_force"]
M_ACCEL_BIAS = _L["accel_bias"]
M_GYRO_DRIFT = _L["gyro_drift"]
M_GYRO_SCALE = _L["gyro_scale"]
M_MAG_INCL = _L["mag_incl"]
M_SOFT_IRON = _L["soft_iron"]
M_COMPASS_BIAS = _L["compass_bias"]
M_RANGE_SCALE = _L["range_scale"]
M_RANGE_BIAS = _L["range_bias"]
M_C_A = _L["c_a"]
M_C_G = _L["c_g"]
M_ACCEL_REST = _L["accel_rest"]
M_GYRO_REST = _L["gyro_rest"]
M_ACCEL_SAT = _L["accel_sat"]
M_GYRO_SAT = _L["gyro_sat"]
M_ADC_MAX = _L["adc_max"]
M_GYRO_SIGMA_ON = _L["gyro_sigma_on"]
M_GYRO_SIGMA_OFF = _L["gyro_sigma_off"]
M_ACCEL_SIGMA_ON = _L["accel_sigma_on"]
M_ACCEL_SIGMA_OFF = _L["accel_sigma_off"]
M_COMPASS_SIGMA = _L["compass_sigma"]
M_RANGE_SIGMA = _L["range_sigma"]
M_MOTORS_ON = _L["motors_on"]
M_RANGE_NUM = _L["range_num"]
M_RANGE_OFF_CM = _L["range_off_cm"]
M_RANGE_COUNT_OFF = _L["range_count_off"]
M_RANGE_MAX = _L["range_max"]
MODEL_SIZE = _L["_size"]

#: Physics step [s]: 1 kHz, 20 steps per 50 Hz control tick (MODEL.md).
PHYSICS_DT_S = 0.001
#: Ground-effect thrust ratio is capped here (the Cheeseman-Bennett form diverges at the floor).
GROUND_EFFECT_MAX_GAIN = 3.0
#: Gain of the term that pulls the quaternion's norm back to 1 [1/s]; it does not change
#: the attitude, only removes the integrator's slow norm drift.
QUAT_NORM_GAIN = 1.0


def nominal_model(params: VehicleParams = NOMINAL) -> np.ndarray:
    """The model vector of ``params`` with every effect neutral.

    Parameters
    ----------
    params : VehicleParams
        The vehicle.

    Returns
    -------
    numpy.ndarray
        ``float64[MODEL_SIZE]``, laid out by the ``M_*`` indices.
    """
    b, rot, mot, gnd, sen = params.body, params.rotor, params.motor, params.ground, params.sensors
    m = np.zeros(MODEL_SIZE)
    m[M_MASS] = b.mass_kg
    m[M_INERTIA : M_INERTIA + 3] = b.inertia_kgm2
    m[M_GRAVITY] = b.gravity_mps2
    m[M_KT] = rot.thrust_coeff_N_per_radps2
    m[M_YAW_ARM] = rot.yaw_arm_m
    m[M_ROTOR_RADIUS] = rot.radius_m
    # MODEL.md: M1 and M3 counter-clockwise seen from above, so their reaction torque on
    # the body is clockwise from above = +z in FRD: Mz = K (F1 - F2 + F3 - F4).
    m[M_SPIN : M_SPIN + 4] = (1.0, -1.0, 1.0, -1.0)
    d = b.arm_m
    m[M_ROTOR_POS : M_ROTOR_POS + 12] = (d, 0, 0, 0, -d, 0, -d, 0, 0, 0, d, 0)
    m[M_TAU : M_TAU + 4] = mot.time_constant_s
    m[M_CURVE_A : M_CURVE_A + 4] = mot.curve_a
    m[M_CURVE_B : M_CURVE_B + 4] = mot.curve_b
    m[M_CURVE_C : M_CURVE_C + 4] = mot.curve_c
    m[M_DEAD_ZONE : M_DEAD_ZONE + 4] = mot.dead_zone_us
    m[M_PWM_MIN] = mot.pwm_min_us
    m[M_PWM_MAX] = mot.pwm_max_us
    m[M_MOTOR_SCALE : M_MOTOR_SCALE + 4] = 1.0
    m[M_HOVER_OMEGA] = params.hover_omega_radps
    f, hf = gnd.feet_from_centre_m, gnd.feet_below_com_m
    m[M_FEET_POS : M_FEET_POS + 12] = (f, 0, hf, 0, -f, hf, -f, 0, hf, 0, f, hf)
    m[M_K_SPRING] = gnd.spring_N_per_m
    m[M_K_DAMP] = gnd.damper_Ns_per_m
    m[M_FRICTION] = gnd.friction_coeff
    m[M_FRICTION_V] = gnd.friction_smoothing_mps
    m[M_GROUND_MAX_GAIN] = GROUND_EFFECT_MAX_GAIN
    m[M_IMU_POS : M_IMU_POS + 3] = sen.imu_position_m
    m[M_GYRO_SCALE : M_GYRO_SCALE + 3] = 1.0
    m[M_RANGE_SCALE] = 1.0
    m[M_C_A] = sen.accel_count_mps2
    m[M_C_G] = sen.gyro_count_radps
    m[M_ACCEL_REST : M_ACCEL_REST + 3] = sen.accel_rest_count
    m[M_GYRO_REST] = sen.gyro_rest_count
    m[M_ACCEL_SAT] = sen.accel_saturation_mps2
    m[M_GYRO_SAT] = sen.gyro_saturation_radps
    m[M_ADC_MAX] = sen.adc_max_count
    rate_hz = 1.0 / params.firmware.period_s
    # eq 4.19: variance = spectral power x sample rate.
    m[M_GYRO_SIGMA_ON : M_GYRO_SIGMA_ON + 3] = np.radians(
        np.sqrt(np.array(sen.gyro_psd_on_deg2ps2_per_hz) * rate_hz)
    )
    m[M_GYRO_SIGMA_OFF : M_GYRO_SIGMA_OFF + 3] = np.radians(
        np.sqrt(np.array(sen.gyro_psd_off_deg2ps2_per_hz) * rate_hz)
    )
    m[M_ACCEL_SIGMA_ON : M_ACCEL_SIGMA_ON + 3] = np.sqrt(
        np.array(sen.accel_psd_on_m2ps4_per_hz) * rate_hz
    )
    m[M_ACCEL_SIGMA_OFF : M_ACCEL_SIGMA_OFF + 3] = sen.accel_rms_off_mps2
    m[M_COMPASS_SIGMA] = math.radians(math.sqrt(sen.compass_psd_deg2_per_hz * rate_hz))
    m[M_RANGE_SIGMA] = sen.range_noise_rms_count
    m[M_MOTORS_ON] = sen.motors_on_threshold_radps
    m[M_RANGE_NUM] = sen.range_numerator
    m[M_RANGE_OFF_CM] = sen.range_offset_cm
    m[M_RANGE_COUNT_OFF] = sen.range_count_offset
    m[M_RANGE_MAX] = sen.range_max_m
    return m


def rest_state(
    params: VehicleParams = NOMINAL, model: np.ndarray | None = None, heading_deg: float = 0.0
) -> np.ndarray:
    """The vehicle at rest on its four feet, level, facing ``heading_deg``, motors stopped.

    The feet are compressed by exactly ``m g0 / (4 K_spring)``, so the state is an
    equilibrium of :func:`derivative` (up to rounding), and the height is
    ``params.rest_height_m``.

    Parameters
    ----------
    params : VehicleParams
        The vehicle.
    model : numpy.ndarray, optional
        A model vector (with effects); when given, its mass and feet define the rest.
    heading_deg : float
        Yaw psi [deg] the vehicle is set down at (0: facing north, MODEL.md's zero state).

    Returns
    -------
    numpy.ndarray
        ``float64[STATE_SIZE]``.
    """
    if model is None:
        model = nominal_model(params)
    x = np.zeros(STATE_SIZE)
    # A rotation by psi about the down axis; at 0 exactly the identity quaternion.
    half_rad = 0.5 * math.radians(float(heading_deg))
    x[X_QUAT] = math.cos(half_rad)
    x[X_QUAT + 3] = math.sin(half_rad)
    feet_z = model[M_FEET_POS + 2 : M_FEET_POS + 12 : 3]
    weight_N = model[M_MASS] * model[M_GRAVITY]
    compression_m = weight_N / (MOTOR_COUNT * model[M_K_SPRING])
    # With a centre-of-mass offset the feet share the load unequally: started level, the
    # craft settles onto its slight tilt in a fraction of a second.
    x[X_POS + 2] = -(float(np.mean(feet_z)) - compression_m)
    return x


@njit(cache=True)
def rotation_matrix(x: np.ndarray, R: np.ndarray) -> None:
    """Fill ``R`` (3x3) with the body -> NED rotation of the quaternion in ``x[X_QUAT:]``.

    The quaternion is normalised here, so the rotation is orthonormal even if the state's
    quaternion has drifted.
    """
    qw, qx, qy, qz = x[X_QUAT], x[X_QUAT + 1], x[X_QUAT + 2], x[X_QUAT + 3]
    s = 1.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    R[0, 0] = 1.0 - 2.0 * s * (qy * qy + qz * qz)
    R[0, 1] = 2.0 * s * (qx * qy - qw * qz)
    R[0, 2] = 2.0 * s * (qx * qz + qw * qy)
    R[1, 0] = 2.0 * s * (qx * qy + qw * qz)
    R[1, 1] = 1.0 - 2.0 * s * (qx * qx + qz * qz)
    R[1, 2] = 2.0 * s * (qy * qz - qw * qx)
    R[2, 0] = 2.0 * s * (qx * qz - qw * qy)
    R[2, 1] = 2.0 * s * (qy * qz + qw * qx)
    R[2, 2] = 1.0 - 2.0 * s * (qx * qx + qy * qy)


@njit(cache=True)
def euler_angles(x: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (phi, theta, psi) [rad] of the attitude in ``x`` (yaw applied first)."""
    qw, qx, qy, qz = x[X_QUAT], x[X_QUAT + 1], x[X_QUAT + 2], x[X_QUAT + 3]
    n = qw * qw + qx * qx + qy * qy + qz * qz
    phi = math.atan2(2.0 * (qw * qx + qy * qz), n - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (qw * qy - qz * qx) / n
    theta = math.asin(min(1.0, max(-1.0, s)))
    psi = math.atan2(2.0 * (qw * qz + qx * qy), n - 2.0 * (qy * qy + qz * qz))
    return phi, theta, psi


@njit(cache=True)
def rotor_target(pwm_us: np.ndarray, model: np.ndarray, out_radps: np.ndarray) -> None:
    """Steady rotor speeds [rad/s] for integer servo widths ``pwm_us`` (before battery sag).

    Saturation to [pwm_min, pwm_max], zero below each dead zone, the quadratic clamped at 0
    and held at its vertex above it, times the ``motor_gain`` scale. A width of 0 (the
    firmware's "stopped") saturates to 1000 us, below every dead zone.
    """
    for i in range(MOTOR_COUNT):
        u = min(max(float(pwm_us[i]), model[M_PWM_MIN]), model[M_PWM_MAX])
        if u < model[M_DEAD_ZONE + i]:
            out_radps[i] = 0.0
            continue
        a, b, c = model[M_CURVE_A + i], model[M_CURVE_B + i], model[M_CURVE_C + i]
        u = min(u, -b / (2.0 * a))
        out_radps[i] = max(a * u * u + b * u + c, 0.0) * model[M_MOTOR_SCALE + i]


@njit(cache=True)
def derivative(
    x: np.ndarray,
    t_s: float,
    target_radps: np.ndarray,
    model: np.ndarray,
    ground: bool,
    dx: np.ndarray,
) -> None:
    """Time derivative of the full state (MODEL.md's rigid body, feet, motors, effects).

    Parameters
    ----------
    x : numpy.ndarray
        State, ``float64[STATE_SIZE]``.
    t_s : float
        Time since power-on [s] (the ``battery_sag`` rate reads it).
    target_radps : numpy.ndarray
        Steady rotor speeds from :func:`rotor_target` [rad/s], ``float64[4]``.
    model : numpy.ndarray
        Model vector.
    ground : bool
        Whether the floor (z = 0) exists.
    dx : numpy.ndarray
        Output, ``float64[STATE_SIZE]``.
    """
    u, v, w = x[X_VEL], x[X_VEL + 1], x[X_VEL + 2]
    qw, qx, qy, qz = x[X_QUAT], x[X_QUAT + 1], x[X_QUAT + 2], x[X_QUAT + 3]
    p, q, r = x[X_RATE], x[X_RATE + 1], x[X_RATE + 2]
    pz = x[X_POS + 2]

    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    s = 1.0 / n2
    r00 = 1.0 - 2.0 * s * (qy * qy + qz * qz)
    r01 = 2.0 * s * (qx * qy - qw * qz)
    r02 = 2.0 * s * (qx * qz + qw * qy)
    r10 = 2.0 * s * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * s * (qx * qx + qz * qz)
    r12 = 2.0 * s * (qy * qz - qw * qx)
    r20 = 2.0 * s * (qx * qz - qw * qy)
    r21 = 2.0 * s * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * s * (qx * qx + qy * qy)

    mass = model[M_MASS]
    kt = model[M_KT]
    yaw_arm = model[M_YAW_ARM]
    ground_k = model[M_GROUND_K]
    flap = model[M_FLAP]

    # Forces [N] and moments [N m] in body axes, gravity excluded.
    fx = -model[M_DRAG] * u
    fy = -model[M_DRAG] * v
    fz = 0.0
    mx = 0.0
    my = 0.0
    mz = 0.0
    for i in range(MOTOR_COUNT):
        om = max(x[X_ROTOR + i], 0.0)
        rx = model[M_ROTOR_POS + 3 * i]
        ry = model[M_ROTOR_POS + 3 * i + 1]
        rz = model[M_ROTOR_POS + 3 * i + 2]
        thrust = kt * om * om
        if ground_k > 0.0:
            # Cheeseman-Bennett: T / T_inf = 1 / (1 - k (R / 4 z_r)^2), z_r the rotor height.
            z_r = max(-(pz + r20 * rx + r21 * ry + r22 * rz), 1e-3)
            ratio = model[M_ROTOR_RADIUS] / (4.0 * z_r)
            denom = 1.0 - ground_k * ratio * ratio
            gain = model[M_GROUND_MAX_GAIN]
            if denom > 1.0 / gain:
                gain = 1.0 / denom
            thrust *= gain
        # Thrust (0, 0, -T) at r: moment r x F = (-ry T, rx T, 0).
        fz -= thrust
        mx -= ry * thrust
        my += rx * thrust
        mz += model[M_SPIN + i] * yaw_arm * thrust
        if flap != 0.0:
            # The disc tilts away from the air it meets: a moment k_f omega (z x v_rotor).
            vrx = u + q * rz - r * ry
            vry = v + r * rx - p * rz
            mx -= flap * om * vry
            my += flap * om * vrx

    if ground:
        ks, kd = model[M_K_SPRING], model[M_K_DAMP]
        fc, fv = model[M_FRICTION], model[M_FRICTION_V]
        for i in range(4):
            bx = model[M_FEET_POS + 3 * i]
            by = model[M_FEET_POS + 3 * i + 1]
            bz = model[M_FEET_POS + 3 * i + 2]
            depth = pz + r20 * bx + r21 * by + r22 * bz
            if depth <= 0.0:
                continue
            # Foot velocity: body axes, then NED.
            vbx = u + q * bz - r * by
            vby = v + r * bx - p * bz
            vbz = w + p * by - q * bx
            vnx = r00 * vbx + r01 * vby + r02 * vbz
            vny = r10 * vbx + r11 * vby + r12 * vbz
            vnz = r20 * vbx + r21 * vby + r22 * vbz
            normal = ks * depth + kd * vnz
            if normal <= 0.0:
                continue
            fnx = -fc * normal * math.tanh(vnx / fv)
            fny = -fc * normal * math.tanh(vny / fv)
            fnz = -normal
            # NED force to body axes (R^T), then its moment about the centre of mass.
            gbx = r00 * fnx + r10 * fny + r20 * fnz
            gby = r01 * fnx + r11 * fny + r21 * fnz
            gbz = r02 * fnx + r12 * fny + r22 * fnz
            fx += gbx
            fy += gby
            fz += gbz
            mx += by * gbz - bz * gby
            my += bz * gbx - bx * gbz
            mz += bx * gby - by * gbx

    g = model[M_GRAVITY]
    # m dv/dt = F + m R^T g_I - m (omega x v)
    inv_mass = 1.0 / mass
    dx[X_VEL] = fx * inv_mass + g * r20 - (q * w - r * v)
    dx[X_VEL + 1] = fy * inv_mass + g * r21 - (r * u - p * w)
    dx[X_VEL + 2] = fz * inv_mass + g * r22 - (p * v - q * u)
    ix, iy, iz = model[M_INERTIA], model[M_INERTIA + 1], model[M_INERTIA + 2]
    # I domega/dt = M - omega x (I omega), I diagonal (eq 3.8)
    dx[X_RATE] = (mx - (iz - iy) * q * r) / ix
    dx[X_RATE + 1] = (my - (ix - iz) * r * p) / iy
    dx[X_RATE + 2] = (mz - (iy - ix) * p * q) / iz
    # dp/dt = R v
    dx[X_POS] = r00 * u + r01 * v + r02 * w
    dx[X_POS + 1] = r10 * u + r11 * v + r12 * w
    dx[X_POS + 2] = r20 * u + r21 * v + r22 * w
    # dq/dt = 1/2 q (x) (0, omega), plus a pull of the norm back to 1.
    k = QUAT_NORM_GAIN * (1.0 - n2)
    dx[X_QUAT] = 0.5 * (-qx * p - qy * q - qz * r) + k * qw
    dx[X_QUAT + 1] = 0.5 * (qw * p + qy * r - qz * q) + k * qx
    dx[X_QUAT + 2] = 0.5 * (qw * q + qz * p - qx * r) + k * qy
    dx[X_QUAT + 3] = 0.5 * (qw * r + qx * q - qy * p) + k * qz

    battery = 1.0 - model[M_BATT_RATE_T] * t_s - model[M_BATT_RATE_Q] * x[X_CHARGE]
    battery = max(battery, 0.0)
    draw = 0.0
    inv_om0 = 1.0 / model[M_HOVER_OMEGA]
    for i in range(MOTOR_COUNT):
        om = x[X_ROTOR + i]
        dx[X_ROTOR + i] = (target_radps[i] * battery - om) / model[M_TAU + i]
        ratio = om * inv_om0
        draw += ratio * ratio * ratio
    # Charge drawn in hover-seconds: the current grows as the rotor power, omega^3.
    dx[X_CHARGE] = 0.25 * draw


@njit(cache=True)
def rk4_step(
    x: np.ndarray,
    t_s: float,
    dt_s: float,
    target_radps: np.ndarray,
    model: np.ndarray,
    ground: bool,
    work: np.ndarray,
) -> None:
    """Advance ``x`` in place by one classical Runge-Kutta step of ``dt_s`` [s].

    ``work`` is scratch, ``float64[5, STATE_SIZE]``, so that the step allocates nothing.
    """
    k1, k2, k3, k4, xt = work[0], work[1], work[2], work[3], work[4]
    n = x.shape[0]
    derivative(x, t_s, target_radps, model, ground, k1)
    for j in range(n):
        xt[j] = x[j] + 0.5 * dt_s * k1[j]
    derivative(xt, t_s + 0.5 * dt_s, target_radps, model, ground, k2)
    for j in range(n):
        xt[j] = x[j] + 0.5 * dt_s * k2[j]
    derivative(xt, t_s + 0.5 * dt_s, target_radps, model, ground, k3)
    for j in range(n):
        xt[j] = x[j] + dt_s * k3[j]
    derivative(xt, t_s + dt_s, target_radps, model, ground, k4)
    for j in range(n):
        x[j] += dt_s / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


#: Servo commands remembered for the ``latency`` effect: 64 ticks, 1.28 s at 50 Hz.
SERVO_HISTORY = 64


@njit(cache=True)
def plant_tick(
    x: np.ndarray,
    tick: int,
    t0_s: float,
    period_s: float,
    substeps: int,
    servo_history: np.ndarray,
    model: np.ndarray,
    ground: bool,
    target: np.ndarray,
    work: np.ndarray,
) -> None:
    """Integrate one control period after tick ``tick`` (``substeps`` RK4 steps).

    Parameters
    ----------
    x : numpy.ndarray
        State, advanced in place.
    tick : int
        Index of the control tick that just ran; its command is
        ``servo_history[tick % SERVO_HISTORY]``.
    t0_s : float
        Time of tick 0 since power-on [s]; tick ``k`` is at ``t0_s + k period_s``.
    period_s : float
        Control period [s].
    substeps : int
        RK4 steps per period.
    servo_history : numpy.ndarray
        ``int64[SERVO_HISTORY, 4]`` ring of servo widths [us] by tick; the command in force
        at time t is the one of tick ``floor((t - t0 - latency) / period)``, the latency
        rounded to whole steps (ticks before 0 mean stopped).
    model : numpy.ndarray
        Model vector.
    ground : bool
        Whether the floor exists.
    target, work : numpy.ndarray
        Scratch: ``float64[4]`` and ``float64[5, STATE_SIZE]``.
    """
    dt = period_s / substeps
    # The latency in whole physics steps: the command of tick j drives the motors from
    # step j * substeps + lag on (1 ms resolution at 1 kHz).
    lag = round(model[M_LATENCY] / dt)
    active = -(1 << 62)
    for s in range(substeps):
        t = t0_s + tick * period_s + s * dt
        j = (tick * substeps + s - lag) // substeps
        if j != active:
            if j < 0 or tick - j >= SERVO_HISTORY:
                for i in range(MOTOR_COUNT):
                    target[i] = 0.0
            else:
                rotor_target(servo_history[j % SERVO_HISTORY], model, target)
            active = j
        rk4_step(x, t, dt, target, model, ground, work)


def rigid_body_derivative(
    state: np.ndarray, omega_radps: np.ndarray, params: VehicleParams = NOMINAL
) -> np.ndarray:
    """Derivative of the rigid-body state for given rotor speeds, without the floor.

    For numerical linearization: the same kernel as the simulation (:func:`derivative`)
    with the rotor speeds imposed and no ground contact. Position, velocity, quaternion and
    rates only; the rotor-speed dynamics are left out.

    Parameters
    ----------
    state : numpy.ndarray
        ``float64[13]`` (position NED [m], body velocity [m/s], quaternion body -> NED
        scalar first, body rates [rad/s]) or a full ``float64[STATE_SIZE]`` state.
    omega_radps : numpy.ndarray
        Rotor speeds omega_1..omega_4 [rad/s].
    params : VehicleParams
        The vehicle.

    Returns
    -------
    numpy.ndarray
        ``float64[13]``, the time derivative of the first 13 state entries.
    """
    x = np.zeros(STATE_SIZE)
    x[:RIGID_SIZE] = np.asarray(state, dtype=float)[:RIGID_SIZE]
    x[X_ROTOR : X_ROTOR + 4] = np.asarray(omega_radps, dtype=float)
    dx = np.zeros(STATE_SIZE)
    derivative(x, 0.0, np.zeros(MOTOR_COUNT), nominal_model(params), False, dx)
    return dx[:RIGID_SIZE]
