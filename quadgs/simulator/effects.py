"""The effects the nominal model leaves out (MODEL.md's last table), injectable by id.

An effect is written ``id`` or ``id:name=value,name=value`` (``--effect ground_effect:k=2.0``,
``motor_gain:motor=3,scale=0.95``); :func:`parse_effect` turns it into an :class:`Effect` with
every parameter typed and defaulted. :func:`build_model` folds a vehicle and its effects into
the numeric model vector that the plant and sensor kernels read; with no effects it is the
nominal model (every effect at its neutral value).

==========================  ==============================================================
id                          parameters (default) [unit]: what changes
==========================  ==============================================================
ground_effect               k (1.0): thrust x 1 / (1 - k (R / 4 z_r)^2), z_r each rotor's
                            height above the floor; the ratio is capped at 3
battery_sag                 rate_per_s (0.0005) [1/s], per_charge (0) [1/hover-second]: the
                            static curves scaled by 1 - rate_per_s t - per_charge Q, Q the
                            charge drawn (hover-seconds; current taken as omega^3)
motor_gain                  motor (1) [1..4], scale (0.95): that motor's static curve x scale
motor_lag                   tau (0.25) [s], motor (0) [0 = all, 1..4]: the motor time constant
drag                        c (0.2) [N s/m]: F = -c (u, v) on body x, y; the accelerometer
                            then reads specific force (specific_force = 1) as a real one does
accel_specific_force        (none): the accelerometer reads specific force (eq 4.11)
mass                        delta_kg (0.05) [kg], kg (0 = not given) [kg]: the mass
inertia                     scale (1.2), ix, iy, iz (0 = scale x nominal) [kg m^2]
com_offset                  x (0.01), y (0) [m]: centre of mass from the frame's centre, body
gyro_bias_drift             x (0.40), y (0.40), z (0.93) [deg/s per s]: bias = rate x t
                            (chapter 9's figures), t since power-on
gyro_scale                  x, y, z (1.05 each): measured rate = scale x rate
mag_inclination             deg (60) [deg]: the field dips below north; the 2-axis compass
                            reads the tilted projection
compass_soft_iron           a (3), b (0), c (1), d (0) [deg]: heading error
                            a sin psi + b cos psi + c sin 2 psi + d cos 2 psi
latency                     s (0.03) [s]: delay between the firmware's command and the motors
                            (1 ms resolution, at most 1.2 s)
yaw_torque                  k (0.032) [m]: K = K_M / K_T
blade_flapping              k_f (1e-5) [N m per (rad/s)(m/s)]: per rotor a moment
                            k_f omega_i (z x v_rotor), tilting the disc away from its airspeed
accel_bias                  x, y, z (0.1 each) [m/s^2]: added to the reading (thesis sign: +g
                            on z at rest)
compass_bias                deg (5) [deg]: constant heading offset
rangefinder_bias            s (1.05), b (0) [m]: the range reads s d + b
==========================  ==============================================================
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from quadgs.errors import QuadgsError
from quadgs.simulator import plant
from quadgs.simulator.params import NOMINAL, VehicleParams


class EffectError(QuadgsError, ValueError):
    """An effect spec that names an unknown effect or parameter, or a bad value."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of an effect: its default, unit, kind and allowed range."""

    default: float
    unit: str
    integer: bool = False
    low: float = -math.inf
    high: float = math.inf


@dataclass(frozen=True)
class EffectSpec:
    """An effect: what it is and its parameters."""

    description: str
    params: Mapping[str, ParamSpec]


def _p(default: float, unit: str = "", low: float = -math.inf, high: float = math.inf) -> ParamSpec:
    return ParamSpec(default, unit, False, low, high)


def _motor(default: int, low: int) -> ParamSpec:
    return ParamSpec(default, "motor", True, low, 4)


SPECS: Mapping[str, EffectSpec] = {
    "ground_effect": EffectSpec("thrust gain near the floor", {"k": _p(1.0, "", 0.0)}),
    "battery_sag": EffectSpec(
        "rotor speed falls as the battery discharges",
        {"rate_per_s": _p(0.0005, "1/s", 0.0), "per_charge": _p(0.0, "1/hover-s", 0.0)},
    ),
    "motor_gain": EffectSpec(
        "one motor's static curve scaled", {"motor": _motor(1, 1), "scale": _p(0.95, "", 0.0)}
    ),
    "motor_lag": EffectSpec(
        "motor time constant differs",
        {"tau": _p(0.25, "s", 1e-3), "motor": _motor(0, 0)},
    ),
    "drag": EffectSpec(
        "translational drag, with a specific-force accelerometer",
        {"c": _p(0.2, "N s/m", 0.0), "specific_force": ParamSpec(1, "0/1", True, 0, 1)},
    ),
    "accel_specific_force": EffectSpec("the accelerometer reads specific force", {}),
    "mass": EffectSpec(
        "mass differs", {"delta_kg": _p(0.05, "kg"), "kg": _p(0.0, "kg (0: use delta_kg)", 0.0)}
    ),
    "inertia": EffectSpec(
        "inertia differs",
        {
            "scale": _p(1.2, "", 1e-3),
            "ix": _p(0.0, "kg m^2 (0: scale)", 0.0),
            "iy": _p(0.0, "kg m^2 (0: scale)", 0.0),
            "iz": _p(0.0, "kg m^2 (0: scale)", 0.0),
        },
    ),
    "com_offset": EffectSpec(
        "centre of mass off the axis", {"x": _p(0.01, "m", -0.1, 0.1), "y": _p(0.0, "m", -0.1, 0.1)}
    ),
    "gyro_bias_drift": EffectSpec(
        "gyro bias ramps in flight",
        {"x": _p(0.40, "deg/s/s"), "y": _p(0.40, "deg/s/s"), "z": _p(0.93, "deg/s/s")},
    ),
    "gyro_scale": EffectSpec(
        "gyro scale factor error", {"x": _p(1.05, ""), "y": _p(1.05, ""), "z": _p(1.05, "")}
    ),
    "mag_inclination": EffectSpec(
        "the field dips; a 2-axis compass errs when tilted", {"deg": _p(60.0, "deg", -90.0, 90.0)}
    ),
    "compass_soft_iron": EffectSpec(
        "heading error that varies with heading",
        {"a": _p(3.0, "deg"), "b": _p(0.0, "deg"), "c": _p(1.0, "deg"), "d": _p(0.0, "deg")},
    ),
    "latency": EffectSpec(
        "delay between the firmware's command and the motors", {"s": _p(0.03, "s", 0.0, 1.2)}
    ),
    "yaw_torque": EffectSpec("K = K_M / K_T differs", {"k": _p(0.032, "m", 0.0)}),
    "blade_flapping": EffectSpec(
        "rotor disc tilts in translation", {"k_f": _p(1e-5, "N m s^2/(rad m)")}
    ),
    "accel_bias": EffectSpec(
        "accelerometer bias after calibration",
        {"x": _p(0.1, "m/s^2"), "y": _p(0.1, "m/s^2"), "z": _p(0.1, "m/s^2")},
    ),
    "compass_bias": EffectSpec("constant heading offset", {"deg": _p(5.0, "deg")}),
    "rangefinder_bias": EffectSpec(
        "range reads scaled or offset", {"s": _p(1.05, "", 1e-3), "b": _p(0.0, "m")}
    ),
}

#: Every effect id of MODEL.md's last table, in its order.
EFFECT_IDS: tuple[str, ...] = tuple(SPECS)


@dataclass(frozen=True)
class Effect:
    """One effect with all its parameters (defaults filled in).

    Attributes
    ----------
    id : str
        One of :data:`EFFECT_IDS`.
    params : tuple of (str, float)
        Every parameter of the effect, in the order of its spec.
    """

    id: str
    params: tuple[tuple[str, float], ...]

    @property
    def parameters(self) -> dict[str, float]:
        """The parameters as a dict name -> value."""
        return dict(self.params)

    def spec(self) -> str:
        """The effect written back in the ``id:name=value,...`` form (round-trips)."""
        if not self.params:
            return self.id
        return self.id + ":" + ",".join(f"{k}={_fmt(v)}" for k, v in self.params)

    def __str__(self) -> str:
        return self.spec()


def _fmt(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def make_effect(effect_id: str, **params: float) -> Effect:
    """Build an :class:`Effect` from keyword parameters, checked like :func:`parse_effect`."""
    return _build(effect_id, {k: str(v) for k, v in params.items()}, str(effect_id))


def parse_effect(text: str) -> Effect:
    """Parse ``id`` or ``id:name=value,...`` into an :class:`Effect`.

    Parameters
    ----------
    text : str
        The spec, e.g. ``"ground_effect:k=2.0"``.

    Returns
    -------
    Effect

    Raises
    ------
    EffectError
        For an unknown id (the message lists the known ids), an unknown or repeated
        parameter (the message lists the effect's parameters), a malformed pair or a value
        that is not a number or out of range.
    """
    text = text.strip()
    effect_id, _, rest = text.partition(":")
    effect_id = effect_id.strip()
    given: dict[str, str] = {}
    if rest.strip():
        for pair in rest.split(","):
            name, eq, value = pair.partition("=")
            name = name.strip()
            if not eq or not name or not value.strip():
                raise EffectError(f"effect {text!r}: expected name=value, got {pair.strip()!r}")
            if name in given:
                raise EffectError(f"effect {text!r}: parameter {name!r} given twice")
            given[name] = value.strip()
    return _build(effect_id, given, text)


def _build(effect_id: str, given: Mapping[str, str], text: str) -> Effect:
    spec = SPECS.get(effect_id)
    if spec is None:
        raise EffectError(f"unknown effect {effect_id!r} in {text!r}; known: {', '.join(SPECS)}")
    values: list[tuple[str, float]] = []
    for name in given:
        if name not in spec.params:
            known = ", ".join(spec.params) or "none"
            raise EffectError(
                f"effect {effect_id!r} has no parameter {name!r} (in {text!r}); "
                f"its parameters: {known}"
            )
    for name, ps in spec.params.items():
        if name not in given:
            values.append((name, float(ps.default)))
            continue
        raw = given[name]
        if name == "motor" and ps.low == 0 and raw.lower() == "all":
            raw = "0"
        try:
            value = float(raw)
        except ValueError:
            raise EffectError(
                f"effect {effect_id!r}: {name}={raw!r} is not a number (in {text!r})"
            ) from None
        if not math.isfinite(value):
            raise EffectError(f"effect {effect_id!r}: {name}={raw!r} is not finite (in {text!r})")
        if ps.integer and not value.is_integer():
            raise EffectError(f"effect {effect_id!r}: {name}={raw!r} must be a whole number")
        if not ps.low <= value <= ps.high:
            raise EffectError(
                f"effect {effect_id!r}: {name}={raw} is outside [{_fmt(ps.low)}, {_fmt(ps.high)}]"
                + (f" {ps.unit}" if ps.unit else "")
            )
        values.append((name, value))
    return Effect(effect_id, tuple(values))


def add_effect_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``--effect SPEC`` (repeatable) and ``--seed N`` flags of a simulated vehicle.

    Every command that starts a simulated vehicle (``quadgs``, ``quadgs vehicle``,
    ``quadgs simulate``) takes them with the same meaning; ``parse_effects(args.effect)``
    turns them into effects.
    """
    parser.add_argument(
        "--effect",
        action="append",
        default=[],
        metavar="SPEC",
        help="effect to inject, an id of MODEL.md's last table with its parameters, "
        "e.g. ground_effect:k=2.0 (repeatable)",
    )
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")


def calibration_model(model: np.ndarray) -> np.ndarray:
    """The model vector the boot's offset calibration sees.

    ``accel_bias`` is a bias that appears after the calibration (a temperature change in
    flight, MODEL.md): the readings at rest that the firmware averages into its offsets
    must not carry it, or the calibration would remove it.

    Parameters
    ----------
    model : numpy.ndarray
        A model vector of :func:`build_model`.

    Returns
    -------
    numpy.ndarray
        A copy without the post-calibration biases.
    """
    boot = model.copy()
    boot[plant.M_ACCEL_BIAS : plant.M_ACCEL_BIAS + 3] = 0.0
    return boot


def parse_effects(specs: Iterable[str | Effect]) -> tuple[Effect, ...]:
    """Parse several specs (strings or :class:`Effect`), keeping their order."""
    return tuple(s if isinstance(s, Effect) else parse_effect(s) for s in specs)


def _ground_effect(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_GROUND_K] = e["k"]


def _battery_sag(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_BATT_RATE_T] += e["rate_per_s"]
    m[plant.M_BATT_RATE_Q] += e["per_charge"]


def _motor_gain(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_MOTOR_SCALE + int(e["motor"]) - 1] *= e["scale"]


def _motor_lag(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    motor = int(e["motor"])
    if motor == 0:
        m[plant.M_TAU : plant.M_TAU + 4] = e["tau"]
    else:
        m[plant.M_TAU + motor - 1] = e["tau"]


def _drag(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_DRAG] = e["c"]
    if e["specific_force"]:
        m[plant.M_SPECIFIC_FORCE] = 1.0


def _specific_force(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_SPECIFIC_FORCE] = 1.0


def _mass(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_MASS] = e["kg"] if e["kg"] > 0 else m[plant.M_MASS] + e["delta_kg"]
    if m[plant.M_MASS] <= 0:
        raise EffectError(f"effect 'mass': the mass would be {m[plant.M_MASS]} kg")


def _inertia(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    for k, axis in enumerate(("ix", "iy", "iz")):
        i = plant.M_INERTIA + k
        m[i] = e[axis] if e[axis] > 0 else m[i] * e["scale"]


def _com_offset(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    # Every point the kernels use is relative to the centre of mass.
    for base, count in ((plant.M_ROTOR_POS, 4), (plant.M_FEET_POS, 4), (plant.M_IMU_POS, 1)):
        for k in range(count):
            m[base + 3 * k] -= e["x"]
            m[base + 3 * k + 1] -= e["y"]


def _gyro_bias_drift(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_GYRO_DRIFT : plant.M_GYRO_DRIFT + 3] += np.radians([e["x"], e["y"], e["z"]])


def _gyro_scale(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_GYRO_SCALE : plant.M_GYRO_SCALE + 3] *= (e["x"], e["y"], e["z"])


def _mag_inclination(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_MAG_INCL] = math.radians(e["deg"])


def _soft_iron(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_SOFT_IRON : plant.M_SOFT_IRON + 4] += np.radians([e["a"], e["b"], e["c"], e["d"]])


def _latency(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_LATENCY] += e["s"]
    if m[plant.M_LATENCY] > SPECS["latency"].params["s"].high:
        raise EffectError("effect 'latency': the total latency is over 1.2 s")


def _yaw_torque(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_YAW_ARM] = e["k"]


def _blade_flapping(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_FLAP] += e["k_f"]


def _accel_bias(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_ACCEL_BIAS : plant.M_ACCEL_BIAS + 3] += (e["x"], e["y"], e["z"])


def _compass_bias(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_COMPASS_BIAS] += math.radians(e["deg"])


def _rangefinder_bias(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_RANGE_SCALE] *= e["s"]
    m[plant.M_RANGE_BIAS] += e["b"]


_APPLY: Mapping[str, Callable[[np.ndarray, dict[str, float], VehicleParams], None]] = {
    "ground_effect": _ground_effect,
    "battery_sag": _battery_sag,
    "motor_gain": _motor_gain,
    "motor_lag": _motor_lag,
    "drag": _drag,
    "accel_specific_force": _specific_force,
    "mass": _mass,
    "inertia": _inertia,
    "com_offset": _com_offset,
    "gyro_bias_drift": _gyro_bias_drift,
    "gyro_scale": _gyro_scale,
    "mag_inclination": _mag_inclination,
    "compass_soft_iron": _soft_iron,
    "latency": _latency,
    "yaw_torque": _yaw_torque,
    "blade_flapping": _blade_flapping,
    "accel_bias": _accel_bias,
    "compass_bias": _compass_bias,
    "rangefinder_bias": _rangefinder_bias,
}


def build_model(
    effects: Iterable[str | Effect] = (), params: VehicleParams = NOMINAL
) -> np.ndarray:
    """The model vector of ``params`` with ``effects`` applied in order.

    Parameters
    ----------
    effects : iterable of str or Effect
        Effect specs or parsed effects.
    params : VehicleParams
        The vehicle.

    Returns
    -------
    numpy.ndarray
        ``float64[plant.MODEL_SIZE]``.
    """
    model = plant.nominal_model(params)
    for effect in parse_effects(effects):
        _APPLY[effect.id](model, effect.parameters, params)
    return model
