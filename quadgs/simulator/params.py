"""Parameters of the nominal vehicle (``docs/model.md``), in one place.

Every number of the model card lives here once, with its unit in the name and its source
(the thesis's section, table or equation) beside it. Everything else, the plant, the
sensors, the firmware twin, the design tools, the analyzer, takes a :class:`VehicleParams`
and derives from it; nothing else restates a value.

Frames: NED inertial, FRD body; quaternions scalar first. Motors: M1 front (+x), M2 left
(-y), M3 back (-x), M4 right (+y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

MOTOR_COUNT = 4

#: Table 5.2: PWM [us] at which each motor's steady rotor speed was measured.
TABLE_5_2_PWM_US = (1200.0, 1250.0, 1300.0, 1350.0, 1400.0, 1450.0, 1500.0, 1550.0, 1600.0)
#: Table 5.2: steady rotor speed [rad/s] per motor; ``None`` where nothing was measured.
#: Motor 4's two zero readings (1200, 1250 us) lie in its dead zone and are left out of
#: the fit (MODEL.md), so they are ``None`` here too.
TABLE_5_2_OMEGA_RADPS: tuple[tuple[float | None, ...], ...] = (
    (251.0, 406.2, 521.5, 623.1, 714.2, 804.6, 885.9, None, None),
    (261.8, 417.8, 529.8, 636.6, 728.8, 823.5, 905.8, None, None),
    (128.8, 357.1, 511.0, 651.4, 788.5, 900.6, 1030.4, None, None),
    (None, None, 341.3, 485.8, 578.0, 684.8, 793.7, 872.3, 938.2),
)


@dataclass(frozen=True)
class RigidBodyParams:
    """Mass and inertia of the airframe (thesis 2.2, eq 2.5)."""

    mass_kg: float = 0.976  # 2.2
    inertia_kgm2: tuple[float, float, float] = (0.0081, 0.0081, 0.0162)  # eq 2.5, diagonal
    arm_m: float = 0.29  # d_cm, centre to each motor, fig 2.5
    gravity_mps2: float = 9.81  # g0


@dataclass(frozen=True)
class RotorParams:
    """Propeller coefficients (thesis 5.1, A.1)."""

    thrust_coeff_N_per_radps2: float = 1.46e-5  # K_T, 5.1
    torque_coeff_Nm_per_radps2: float = 3.8e-7  # K_M, 5.1
    radius_m: float = 0.127  # 10 x 4.5 in propeller, A.1

    @property
    def yaw_arm_m(self) -> float:
        """K = K_M / K_T [m]: reaction torque per newton of thrust (5.1)."""
        return self.torque_coeff_Nm_per_radps2 / self.thrust_coeff_N_per_radps2


@dataclass(frozen=True)
class MotorParams:
    """ESC and motor chain: PWM -> saturation -> dead zone -> static curve -> lag (5.2, 5.3).

    ``curve_*`` are the per-motor quadratics ``omega_ss = a u^2 + b u + c`` [rad/s, u in us],
    clamped at 0 and held at their vertex above it. They are the least-squares fit of table
    5.2, except motor 3, which keeps its fitted curvature but passes the trim of table 6.1
    (MODEL.md); :func:`fit_static_curves` recomputes them from the table.
    """

    time_constant_s: float = 0.162  # tau, 5.3, all motors
    pwm_min_us: int = 1000  # 5.2
    pwm_max_us: int = 2000  # 5.2
    dead_zone_us: tuple[int, int, int, int] = (1179, 1184, 1190, 1260)  # table 5.1
    curve_a: tuple[float, float, float, float] = field(default=())  # type: ignore[assignment]
    curve_b: tuple[float, float, float, float] = field(default=())  # type: ignore[assignment]
    curve_c: tuple[float, float, float, float] = field(default=())  # type: ignore[assignment]
    #: Motor 3's trim PWM [us] and slope [rad/s per us] from table 6.1 (MODEL.md).
    motor3_trim_us: float = 1265.9
    motor3_slope_radps_per_us: float = 3.47

    def omega_ss_radps(self, pwm_us: np.ndarray | float, motor: int) -> np.ndarray:
        """Steady rotor speed [rad/s] of ``motor`` (0-based) at ``pwm_us`` [us].

        Saturation to [pwm_min_us, pwm_max_us], zero below the dead zone, the quadratic
        clamped at zero and held at its vertex above it.
        """
        u = np.clip(np.asarray(pwm_us, dtype=float), self.pwm_min_us, self.pwm_max_us)
        a, b, c = self.curve_a[motor], self.curve_b[motor], self.curve_c[motor]
        u_vertex = -b / (2.0 * a)
        u_eval = np.minimum(u, u_vertex)
        omega = np.maximum(a * u_eval**2 + b * u_eval + c, 0.0)
        return np.where(u < self.dead_zone_us[motor], 0.0, omega)


@dataclass(frozen=True)
class GroundParams:
    """Feet on the floor: one-sided spring-dampers with Coulomb friction (3.2)."""

    spring_N_per_m: float = 2393.0  # K_spring each foot, eq 3.13
    damper_Ns_per_m: float = 87.0  # K_damp each foot, eq 3.14 (damping ratio 0.9)
    friction_coeff: float = 0.6  # f_c, eq 3.19
    #: Speed [m/s] over which the friction's sign is smoothed (tanh(v / this)); MODEL.md.
    friction_smoothing_mps: float = 0.01
    feet_below_com_m: float = 0.059  # h_feet, 2.2
    feet_from_centre_m: float = 0.20  # d_feet, fig 2.5


@dataclass(frozen=True)
class SensorParams:
    """Sensors as the firmware reads them (4.2, 4.3, A.4), with their noise (eq 4.19)."""

    adc_max_count: int = 1023  # 10-bit ADC, 3.3 V external reference
    accel_count_mps2: float = 3.3 / 1023 / 0.33 * 9.81  # c_a, the firmware's factor, A.4
    gyro_count_radps: float = 3.3 / 1023 / 0.0033 * math.pi / 180  # c_g, A.4
    accel_rest_count: tuple[int, int, int] = (512, 512, 614)  # x, y at 0 g; z at 1 g
    gyro_rest_count: int = 381
    accel_z_firmware_offset_count: int = 101  # the firmware adds 101 counts = 9.685 m/s^2
    accel_saturation_mps2: float = 3.0 * 9.81  # +-3 g before the ADC
    gyro_saturation_radps: float = math.radians(300.0)  # +-300 deg/s before the ADC
    imu_position_m: tuple[float, float, float] = (0.0, 0.0, -0.052)  # body FRD, 4.3
    #: Noise spectral power, motors on; variance = power * sample rate (eq 4.19).
    gyro_psd_on_deg2ps2_per_hz: tuple[float, float, float] = (0.2453, 0.3012, 0.1961)
    gyro_psd_off_deg2ps2_per_hz: tuple[float, float, float] = (0.0062, 0.0067, 0.0051)
    accel_psd_on_m2ps4_per_hz: tuple[float, float, float] = (0.09325, 0.08853, 0.363)
    #: Motors off: the datasheet's 0.01 m/s^2 rms on x and y, twice that on z (MODEL.md).
    accel_rms_off_mps2: tuple[float, float, float] = (0.01, 0.01, 0.02)
    compass_psd_deg2_per_hz: float = 0.125  # 2.5 deg rms at 50 Hz
    range_noise_rms_count: float = 10.0  # table 10.7
    #: Any rotor faster than this [rad/s] selects the motors-on noise figures.
    motors_on_threshold_radps: float = 50.0
    #: Range finder: ``count = num / (100 d + offset_cm) - count_offset`` (A.4 inverted).
    range_numerator: float = 14883.6
    range_offset_cm: float = 6.7
    range_count_offset: float = 92.8
    range_max_m: float = 0.8  # beyond this the reading holds at its 0.8 m value
    range_period_ticks: int = 2  # read every other control tick: 25 Hz


@dataclass(frozen=True)
class FirmwareParams:
    """The flight program of A.4: timing, estimator tuning, LQR gains and servo bases."""

    period_s: float = 0.02  # T, 50 Hz, 6.3 and A.4
    servo_base_us: tuple[int, int, int, int] = (1254, 1250, 1265, 1322)  # A.4
    #: Discrete LQR gains of A.4, one row per motor, columns in the firmware's error order
    #: e = (W, p, q, r, h_ref - h, phi - phi_ref, theta - theta_ref, psi);
    #: servo_i = (base_i - K_i . e) * StopEngine.
    gains: tuple[tuple[float, ...], ...] = (
        (-50.2411, -0.0010, 10.3008, 29.2160, -52.6785, -0.0011, 13.6871, 28.8420),
        (-45.4481, 12.1344, 0.0260, -26.7392, -46.7762, 16.2633, 0.0357, -25.9454),
        (-38.3183, -0.0008, -12.4337, 22.1882, -40.5667, -0.0008, -16.9002, 22.1049),
        (-45.8393, -12.0604, 0.0262, -26.9735, -47.1624, -16.1509, 0.0360, -26.1643),
    )
    process_noise: tuple[float, float, float] = (5e-5, 5e-5, 2e-4)  # Q diagonal, A.4
    #: R diagonal of A.4 (accelerometer x, y, z, gyro x, y, z, compass cos, sin, unused).
    measurement_noise: tuple[float, ...] = (2.0, 2.0, 1.0, 0.125, 0.125, 0.5, 0.005, 0.005, 0.005)
    height_filter_time_constant_s: float = 0.005  # c = exp(-0.02 / 0.005), A.4
    height_base_m: float = 0.5  # h_ref = 0.5 + Throttle
    landing_armed_above_m: float = 0.20  # the landing cut arms once h exceeded this
    landing_cut_below_m: float = 0.15  # ... and stops the motors below this
    #: v2 only: arm only with h_ref at or below this [m] (PROTOCOL.md).
    arm_max_height_ref_m: float = 0.05
    #: v2 only: while armed with h_ref at or below arm_max_height_ref_m and the height below
    #: landing_cut_below_m, every motor gets this width [us] instead of the LQR's command:
    #: 29 us below the lowest dead zone (M1's 1179 us): no rotor turns, no thrust, no vibration
    #: (docs/model.md, "Firmware").
    ground_idle_us: int = 1150
    failsafe_timeout_s: float = 1.0  # v2: no valid packet for this long
    failsafe_descent_mps: float = 0.2  # v2: h_ref ramps down at this rate
    thesis_offset_readings: int = 5000  # thesis boot: 5000 readings, 10 ms each
    v2_offset_readings: int = 500  # v2 boot: the float mean of 500 readings


@dataclass(frozen=True)
class VehicleParams:
    """The whole nominal vehicle. Use ``dataclasses.replace`` to vary a part."""

    body: RigidBodyParams = field(default_factory=RigidBodyParams)
    rotor: RotorParams = field(default_factory=RotorParams)
    motor: MotorParams = field(default_factory=lambda: fit_static_curves(MotorParams()))
    ground: GroundParams = field(default_factory=GroundParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    firmware: FirmwareParams = field(default_factory=FirmwareParams)

    @property
    def hover_omega_radps(self) -> float:
        """omega0 = sqrt(m g0 / (4 K_T)) [rad/s], 404.9 for the nominal vehicle."""
        weight_N = self.body.mass_kg * self.body.gravity_mps2
        return math.sqrt(weight_N / (MOTOR_COUNT * self.rotor.thrust_coeff_N_per_radps2))

    @property
    def rest_height_m(self) -> float:
        """Height [m] of the centre of mass at rest on its feet: h_feet - m g0 / (4 K_spring)."""
        weight_N = self.body.mass_kg * self.body.gravity_mps2
        return self.ground.feet_below_com_m - weight_N / (MOTOR_COUNT * self.ground.spring_N_per_m)


def fit_static_curves(motor: MotorParams, hover_omega_radps: float | None = None) -> MotorParams:
    """Fill ``motor``'s static curves from table 5.2 (MODEL.md's procedure).

    Least squares per motor over its measured points; motor 3 then keeps its curvature and
    is moved to pass ``(motor3_trim_us, hover_omega_radps)`` with ``motor3_slope_radps_per_us``.

    Parameters
    ----------
    motor : MotorParams
        The motor parameters whose curves to replace.
    hover_omega_radps : float, optional
        omega0 [rad/s]; the nominal vehicle's if not given.

    Returns
    -------
    MotorParams
        A copy with ``curve_a``, ``curve_b`` and ``curve_c`` set.
    """
    if hover_omega_radps is None:
        body, rotor = RigidBodyParams(), RotorParams()
        hover_omega_radps = math.sqrt(
            body.mass_kg * body.gravity_mps2 / (MOTOR_COUNT * rotor.thrust_coeff_N_per_radps2)
        )
    coeffs = []
    for speeds in TABLE_5_2_OMEGA_RADPS:
        pairs = [(u, w) for u, w in zip(TABLE_5_2_PWM_US, speeds, strict=True) if w is not None]
        u, w = np.array(pairs).T
        coeffs.append(np.polyfit(u, w, 2))
    a3 = coeffs[2][0]
    u3 = motor.motor3_trim_us
    b3 = motor.motor3_slope_radps_per_us - 2.0 * a3 * u3
    c3 = hover_omega_radps - a3 * u3**2 - b3 * u3
    coeffs[2] = np.array([a3, b3, c3])
    a, b, c = (tuple(float(x[k]) for x in coeffs) for k in range(3))
    return replace(motor, curve_a=a, curve_b=b, curve_c=c)


NOMINAL = VehicleParams()
"""The nominal vehicle of MODEL.md (immutable, safe to share)."""
