"""The effect registry's simulator half: one :class:`EffectDef` per effect id.

Each entry below is the whole simulator-side knowledge of one effect of MODEL.md's last
table: its id, what it is in plain words, its parameters (default, unit, the range a spec is
refused outside of, and the realistic range a real vehicle shows) and the function that
folds it into the plant's model vector. :mod:`quadgs.simulator.effects` parses specs against
these entries; :mod:`quadgs.analyzer.registry` attaches the analyzer's candidates to the same
ids (the simulator is the pure core below the analyzer, so the link points upwards only from
there), and ``docs/effects.md`` and ``quadgs effects`` are generated from both halves.

Where a new effect goes
-----------------------
1. Here: an apply function and an :class:`EffectDef` in :data:`DEFINITIONS` (MODEL.md's
   order; a new id goes at the end). If it needs a new model-vector slot, add the slot to
   :mod:`quadgs.simulator.plant` and read it in the kernels.
2. In :mod:`quadgs.analyzer.registry`: an :class:`~quadgs.analyzer.registry.EffectAnalysis`
   with its candidate(s) (the classes live in :mod:`quadgs.analyzer.effects`), the channels
   it needs, what it excludes and what it ties with. ``tests/test_effect_registry.py`` fails
   while an id is on one side only.
3. ``quadgs effects --markdown > docs/effects.md`` (a test fails while the page is stale).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from quadgs.errors import QuadgsError
from quadgs.simulator import plant
from quadgs.simulator.params import VehicleParams


class EffectError(QuadgsError, ValueError):
    """An effect spec that names an unknown effect or parameter, or a bad value."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of an effect.

    Attributes
    ----------
    default : float
        The value a spec that omits the parameter gets.
    unit : str
        Its unit ('' for a plain factor).
    integer : bool
        Whole numbers only (a motor index, a switch).
    low, high : float
        A spec outside [low, high] is refused: beyond them the simulator's model breaks
        or the value describes no quadrotor of this size.
    typical : tuple of float, optional
        The realistic range (low, high) a real vehicle of this size shows; None where the
        parameter is an index or a switch.
    doc : str
        What the parameter means, in a few words.
    """

    default: float
    unit: str
    integer: bool = False
    low: float = -math.inf
    high: float = math.inf
    typical: tuple[float, float] | None = None
    doc: str = ""


Apply = Callable[[np.ndarray, dict[str, float], VehicleParams], None]


@dataclass(frozen=True)
class EffectDef:
    """The simulator's description of one effect.

    Attributes
    ----------
    id : str
        The effect's identifier (MODEL.md's last table).
    summary : str
        What the nominal model leaves out, one line.
    doc : str
        How the simulator models it, in plain words.
    params : mapping of str to ParamSpec
        Its parameters, in spec order.
    apply : callable
        ``apply(model, values, params)`` changes the model vector in place.
    """

    id: str
    summary: str
    doc: str
    params: Mapping[str, ParamSpec]
    apply: Apply


def _p(
    default: float,
    unit: str,
    low: float,
    high: float,
    typical: tuple[float, float] | None,
    doc: str = "",
) -> ParamSpec:
    return ParamSpec(default, unit, False, low, high, typical, doc)


def _motor(default: int, low: int, doc: str) -> ParamSpec:
    return ParamSpec(default, "motor", True, low, 4, None, doc)


# ------------------------------------------------------------------------------ thrust
def _ground_effect(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_GROUND_K] = e["k"]


GROUND_EFFECT = EffectDef(
    "ground_effect",
    "thrust gain near the floor",
    "Each rotor's thrust is multiplied by 1 / (1 - k (R / 4 z_r)^2) (Cheeseman-Bennett), "
    "z_r that rotor's height above the floor and R the rotor radius; the ratio is capped "
    "at 3. It matters below about two rotor diameters.",
    {"k": _p(1.0, "", 0.0, 6.0, (0.5, 2.0), "strength (1: Cheeseman-Bennett)")},
    _ground_effect,
)


def _battery_sag(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_BATT_RATE_T] += e["rate_per_s"]
    m[plant.M_BATT_RATE_Q] += e["per_charge"]


BATTERY_SAG = EffectDef(
    "battery_sag",
    "rotor speed falls as the battery discharges",
    "The motors' static curves are scaled by 1 - rate_per_s t - per_charge Q, t the time "
    "since power-on and Q the charge drawn in hover-seconds (current taken as omega^3): "
    "at a constant width the rotors turn a little slower as the flight goes on.",
    {
        "rate_per_s": _p(0.0005, "1/s", 0.0, 0.01, (0.0001, 0.0008), "loss per second"),
        "per_charge": _p(0.0, "1/hover-s", 0.0, 0.05, (0.0, 0.003), "loss per hover-second"),
    },
    _battery_sag,
)


def _motor_gain(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_MOTOR_SCALE + int(e["motor"]) - 1] *= e["scale"]


MOTOR_GAIN = EffectDef(
    "motor_gain",
    "one motor's static curve differs from its identification",
    "That motor's steady rotor speed for a width is multiplied by scale (its thrust by "
    "scale^2): a weak or strong motor, a chipped propeller.",
    {
        "motor": _motor(1, 1, "which motor, 1..4"),
        "scale": _p(0.95, "", 0.5, 1.5, (0.9, 1.05), "rotor speed factor"),
    },
    _motor_gain,
)


def _motor_lag(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    motor = int(e["motor"])
    if motor == 0:
        m[plant.M_TAU : plant.M_TAU + 4] = e["tau"]
    else:
        m[plant.M_TAU + motor - 1] = e["tau"]


MOTOR_LAG = EffectDef(
    "motor_lag",
    "the motors' time constant differs from 0.162 s",
    "The first-order lag between a width and the rotor speed has time constant tau, for "
    "every motor or for one.",
    {
        "tau": _p(0.25, "s", 1e-3, 2.0, (0.12, 0.35), "time constant"),
        "motor": _motor(0, 0, "0 (or all) for every motor, else 1..4"),
    },
    _motor_lag,
)


def _drag(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_DRAG] = e["c"]
    if e["specific_force"]:
        m[plant.M_SPECIFIC_FORCE] = 1.0


DRAG = EffectDef(
    "drag",
    "aerodynamic drag on translation",
    "A force -c (u, v) on the body x and y axes; the accelerometer then reads specific "
    "force (specific_force = 1), as a real one does, so x and y read the tilt low-passed "
    "with the time constant m / c.",
    {
        "c": _p(0.2, "N s/m", 0.0, 5.0, (0.05, 0.5), "drag coefficient"),
        "specific_force": ParamSpec(1, "0/1", True, 0, 1, None, "accelerometer reads it"),
    },
    _drag,
)


def _specific_force(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_SPECIFIC_FORCE] = 1.0


ACCEL_SPECIFIC_FORCE = EffectDef(
    "accel_specific_force",
    "the accelerometer reads specific force, not gravity",
    "The accelerometer reads thrust over mass on z and about zero on x and y in hover "
    "(eq 4.11) instead of gravity in body axes (eq 4.13), the firmware's assumption.",
    {},
    _specific_force,
)


def _mass(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_MASS] = e["kg"] if e["kg"] > 0 else m[plant.M_MASS] + e["delta_kg"]
    if m[plant.M_MASS] <= 0:
        raise EffectError(f"effect 'mass': the mass would be {m[plant.M_MASS]} kg")


MASS = EffectDef(
    "mass",
    "mass differs (a payload)",
    "The vehicle's mass is the nominal 0.976 kg plus delta_kg, or kg when given.",
    {
        "delta_kg": _p(0.05, "kg", -0.5, 1.0, (-0.1, 0.2), "change from the nominal"),
        "kg": _p(0.0, "kg", 0.0, 3.0, None, "the mass itself (0: use delta_kg)"),
    },
    _mass,
)


def _inertia(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    for k, axis in enumerate(("ix", "iy", "iz")):
        i = plant.M_INERTIA + k
        m[i] = e[axis] if e[axis] > 0 else m[i] * e["scale"]


INERTIA = EffectDef(
    "inertia",
    "inertia differs",
    "The moments of inertia are the nominal ones times scale, or ix, iy, iz where given: "
    "the angular response to a moment changes by I_nominal / I.",
    {
        "scale": _p(1.2, "", 0.2, 5.0, (0.8, 1.3), "factor on every axis"),
        "ix": _p(0.0, "kg m^2", 0.0, 0.1, None, "roll inertia (0: scale x nominal)"),
        "iy": _p(0.0, "kg m^2", 0.0, 0.1, None, "pitch inertia (0: scale x nominal)"),
        "iz": _p(0.0, "kg m^2", 0.0, 0.1, None, "yaw inertia (0: scale x nominal)"),
    },
    _inertia,
)


def _com_offset(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    # Every point the kernels use is relative to the centre of mass.
    for base, count in ((plant.M_ROTOR_POS, 4), (plant.M_FEET_POS, 4), (plant.M_IMU_POS, 1)):
        for k in range(count):
            m[base + 3 * k] -= e["x"]
            m[base + 3 * k + 1] -= e["y"]


COM_OFFSET = EffectDef(
    "com_offset",
    "centre of mass off the axis",
    "The centre of mass sits (x, y) from the frame's centre in body axes, so the total "
    "thrust has a lever and the controller must hold a moment.",
    {
        "x": _p(0.01, "m", -0.1, 0.1, (-0.02, 0.02), "forward offset"),
        "y": _p(0.0, "m", -0.1, 0.1, (-0.02, 0.02), "rightward offset"),
    },
    _com_offset,
)


# ----------------------------------------------------------------------------- sensors
def _gyro_bias_drift(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_GYRO_DRIFT : plant.M_GYRO_DRIFT + 3] += np.radians([e["x"], e["y"], e["z"]])


_DRIFT = (-1.0, 1.0)
GYRO_BIAS_DRIFT = EffectDef(
    "gyro_bias_drift",
    "gyro bias drifts in flight",
    "Each gyro's bias ramps at (x, y, z) deg/s per second since power-on (chapter 9's "
    "figures), after the boot calibration removed the initial offset.",
    {
        "x": _p(0.40, "deg/s/s", -5.0, 5.0, _DRIFT, "roll gyro ramp"),
        "y": _p(0.40, "deg/s/s", -5.0, 5.0, _DRIFT, "pitch gyro ramp"),
        "z": _p(0.93, "deg/s/s", -5.0, 5.0, _DRIFT, "yaw gyro ramp"),
    },
    _gyro_bias_drift,
)


def _gyro_scale(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_GYRO_SCALE : plant.M_GYRO_SCALE + 3] *= (e["x"], e["y"], e["z"])


_GYRO_SCALE = (0.95, 1.15)
GYRO_SCALE = EffectDef(
    "gyro_scale",
    "gyro scale factor error",
    "Each gyro reads scale x its rate.",
    {
        "x": _p(1.05, "", 0.5, 2.0, _GYRO_SCALE, "roll gyro scale"),
        "y": _p(1.05, "", 0.5, 2.0, _GYRO_SCALE, "pitch gyro scale"),
        "z": _p(1.05, "", 0.5, 2.0, _GYRO_SCALE, "yaw gyro scale"),
    },
    _gyro_scale,
)


def _mag_inclination(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_MAG_INCL] = math.radians(e["deg"])


MAG_INCLINATION = EffectDef(
    "mag_inclination",
    "the field dips; a 2-axis compass errs when tilted",
    "The earth's field dips deg below north; the 2-axis compass in the frame's plane reads "
    "the tilted projection, so its heading errs when the vehicle tilts.",
    {"deg": _p(60.0, "deg", -90.0, 90.0, (20.0, 70.0), "inclination")},
    _mag_inclination,
)


def _soft_iron(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_SOFT_IRON : plant.M_SOFT_IRON + 4] += np.radians([e["a"], e["b"], e["c"], e["d"]])


_SOFT = (-10.0, 10.0)
COMPASS_SOFT_IRON = EffectDef(
    "compass_soft_iron",
    "heading error that varies with heading",
    "The heading reads off by a sin psi + b cos psi + c sin 2psi + d cos 2psi degrees. "
    "A flight that never turns sees only its value at one heading (a constant offset).",
    {
        "a": _p(3.0, "deg", -45.0, 45.0, _SOFT, "first harmonic, sine"),
        "b": _p(0.0, "deg", -45.0, 45.0, _SOFT, "first harmonic, cosine"),
        "c": _p(1.0, "deg", -45.0, 45.0, _SOFT, "second harmonic, sine"),
        "d": _p(0.0, "deg", -45.0, 45.0, _SOFT, "second harmonic, cosine"),
    },
    _soft_iron,
)


# -------------------------------------------------------------------------- timing etc.
LATENCY_MAX_S = 1.2


def _latency(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_LATENCY] += e["s"]
    if m[plant.M_LATENCY] > LATENCY_MAX_S:
        raise EffectError(f"effect 'latency': the total latency is over {LATENCY_MAX_S} s")


LATENCY = EffectDef(
    "latency",
    "delay between the firmware's command and the motors",
    "The motors see each width s seconds after the firmware writes it (1 ms resolution): "
    "the real board's compass wait and the ESC's servo frame.",
    {"s": _p(0.03, "s", 0.0, LATENCY_MAX_S, (0.005, 0.05), "delay")},
    _latency,
)


def _yaw_torque(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_YAW_ARM] = e["k"]


YAW_TORQUE = EffectDef(
    "yaw_torque",
    "K = K_M / K_T differs",
    "The rotors' reaction torque per newton of thrust is k instead of the nominal 0.026 m.",
    {"k": _p(0.032, "m", 0.0, 0.2, (0.02, 0.04), "K_M / K_T")},
    _yaw_torque,
)


def _blade_flapping(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_FLAP] += e["k_f"]


BLADE_FLAPPING = EffectDef(
    "blade_flapping",
    "rotor disc tilts in translation",
    "Each rotor adds a moment k_f omega_i (z x v_rotor): the disc tilts away from the air "
    "it meets, a moment against the horizontal velocity.",
    {"k_f": _p(1e-5, "N m s^2/(rad m)", 0.0, 1e-3, (5e-6, 2e-5), "flapping coefficient")},
    _blade_flapping,
)


def _accel_bias(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_ACCEL_BIAS : plant.M_ACCEL_BIAS + 3] += (e["x"], e["y"], e["z"])


_ACC = (-0.5, 0.5)
ACCEL_BIAS = EffectDef(
    "accel_bias",
    "accelerometer bias after calibration (temperature)",
    "The accelerometer's reading gains (x, y, z) m/s^2 after the boot calibration (thesis "
    "sign: +g on z at rest); the calibration at rest does not see it.",
    {
        "x": _p(0.1, "m/s^2", -2.0, 2.0, _ACC, "x bias"),
        "y": _p(0.1, "m/s^2", -2.0, 2.0, _ACC, "y bias"),
        "z": _p(0.1, "m/s^2", -2.0, 2.0, _ACC, "z bias"),
    },
    _accel_bias,
)


def _compass_bias(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_COMPASS_BIAS] += math.radians(e["deg"])


COMPASS_BIAS = EffectDef(
    "compass_bias",
    "constant (hard-iron) heading offset",
    "The heading reads deg degrees off at every heading.",
    {"deg": _p(5.0, "deg", -180.0, 180.0, (-10.0, 10.0), "offset")},
    _compass_bias,
)


def _rangefinder_bias(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_RANGE_SCALE] *= e["s"]
    m[plant.M_RANGE_BIAS] += e["b"]


RANGEFINDER_BIAS = EffectDef(
    "rangefinder_bias",
    "range reads scaled or offset (floor material, mounting)",
    "The range finder reads s d + b for a distance d.",
    {
        "s": _p(1.05, "", 0.5, 2.0, (0.95, 1.1), "scale"),
        "b": _p(0.0, "m", -0.5, 0.5, (-0.03, 0.05), "offset"),
    },
    _rangefinder_bias,
)


#: Every effect, in the order of MODEL.md's last table.
DEFINITIONS: tuple[EffectDef, ...] = (
    GROUND_EFFECT,
    BATTERY_SAG,
    MOTOR_GAIN,
    MOTOR_LAG,
    DRAG,
    ACCEL_SPECIFIC_FORCE,
    MASS,
    INERTIA,
    COM_OFFSET,
    GYRO_BIAS_DRIFT,
    GYRO_SCALE,
    MAG_INCLINATION,
    COMPASS_SOFT_IRON,
    LATENCY,
    YAW_TORQUE,
    BLADE_FLAPPING,
    ACCEL_BIAS,
    COMPASS_BIAS,
    RANGEFINDER_BIAS,
)
