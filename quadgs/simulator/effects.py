"""Effects the nominal model leaves out (MODEL.md's last table), injectable by id.

An effect is written ``id`` or ``id:name=value,name=value`` (``--effect ground_effect:k=2.0``,
``motor_gain:motor=3,scale=0.95``); :func:`parse_spec` turns it, against a set of definitions,
into an :class:`Effect` with every parameter typed, defaulted and range-checked and its
:class:`EffectDef` attached. :func:`build_model` folds a vehicle and its effects into the
numeric model vector that the plant and sensor kernels read; with no effects it is the
nominal model (every effect at its neutral value).

The effects themselves (ids, parameters, units, ranges, documentation, implementation) are
the modules of :mod:`quadgs.effects`, which sits above the analyzer's candidate machinery and
so above this package: the simulator never looks an id up, it takes parsed effects
(``quadgs.effects.parse_effects``). ``docs/effects.md`` lists them.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, EffectError, ParamSpec
from quadgs.simulator.params import NOMINAL, VehicleParams

__all__ = [
    "Effect",
    "EffectDef",
    "EffectError",
    "ParamSpec",
    "add_effect_arguments",
    "build_effect",
    "build_model",
    "calibration_model",
    "effect_tuple",
    "parse_spec",
]


@dataclass(frozen=True)
class Effect:
    """One effect with all its parameters (defaults filled in).

    Attributes
    ----------
    id : str
        The effect's id (its definition's).
    params : tuple of (str, float)
        Every parameter of the effect, in the order of its spec.
    definition : EffectDef
        What the effect is and how it changes the model (left out of equality and repr:
        the id names it).
    """

    id: str
    params: tuple[tuple[str, float], ...]
    definition: EffectDef = field(repr=False, compare=False)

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


def build_effect(
    effect_id: str, params: Mapping[str, float], definitions: Mapping[str, EffectDef]
) -> Effect:
    """Build an :class:`Effect` from its parameters, checked like :func:`parse_spec`."""
    return _build(effect_id, {k: str(v) for k, v in params.items()}, str(effect_id), definitions)


def parse_spec(text: str, definitions: Mapping[str, EffectDef]) -> Effect:
    """Parse ``id`` or ``id:name=value,...`` into an :class:`Effect`.

    Parameters
    ----------
    text : str
        The spec, e.g. ``"ground_effect:k=2.0"``.
    definitions : mapping of str to EffectDef
        The known effects by id (``quadgs.effects.REGISTRY``).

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
    return _build(effect_id, given, text, definitions)


def _build(
    effect_id: str, given: Mapping[str, str], text: str, definitions: Mapping[str, EffectDef]
) -> Effect:
    spec = definitions.get(effect_id)
    if spec is None:
        known = ", ".join(definitions)
        raise EffectError(f"unknown effect {effect_id!r} in {text!r}; known: {known}")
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
            unit = f" {ps.unit}" if ps.unit else ""
            realistic = (
                f" (realistic: {_fmt(ps.typical[0])} to {_fmt(ps.typical[1])}{unit})"
                if ps.typical
                else ""
            )
            raise EffectError(
                f"effect {effect_id!r}: {name}={raw} is outside "
                f"[{_fmt(ps.low)}, {_fmt(ps.high)}]{unit}{realistic}"
            )
        values.append((name, value))
    return Effect(effect_id, tuple(values), spec)


def add_effect_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``--effect SPEC`` (repeatable) and ``--seed N`` flags of a simulated vehicle.

    Every command that starts a simulated vehicle (``quadgs``, ``quadgs vehicle``,
    ``quadgs simulate``) takes them with the same meaning;
    ``quadgs.effects.parse_effects(args.effect)`` turns them into effects.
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


def effect_tuple(effects: Iterable[Effect]) -> tuple[Effect, ...]:
    """``effects`` as a tuple, refusing anything but a parsed :class:`Effect`.

    Raises
    ------
    EffectError
        For a spec string (or anything else): the simulator does not look ids up.
    """
    out = tuple(effects)
    for e in out:
        if not isinstance(e, Effect):
            raise EffectError(
                f"effect {e!r} is not parsed: the simulator takes Effect objects "
                "(quadgs.effects.parse_effects turns specs into them)"
            )
    return out


def build_model(effects: Iterable[Effect] = (), params: VehicleParams = NOMINAL) -> np.ndarray:
    """The model vector of ``params`` with ``effects`` applied in order.

    Parameters
    ----------
    effects : iterable of Effect
        Parsed effects (each carries its definition).
    params : VehicleParams
        The vehicle.

    Returns
    -------
    numpy.ndarray
        ``float64[plant.MODEL_SIZE]``.
    """
    model = plant.nominal_model(params)
    for effect in effect_tuple(effects):
        effect.definition.apply(model, effect.parameters, params)
    return model
