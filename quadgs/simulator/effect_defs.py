"""What the simulator knows of an effect: :class:`EffectDef` and its :class:`ParamSpec`.

Each effect of MODEL.md's last table has one module in :mod:`quadgs.effects` whose
``DEFINITION`` is an :class:`EffectDef`: its id, what it is in plain words, its parameters
(default, unit, the range a spec is refused outside of, and the realistic range a real
vehicle shows) and the function that folds it into the plant's model vector. The same module
holds the analyzer's half; the simulator, the pure core below both, knows only these types
and receives each effect parsed, carrying its definition (:class:`~quadgs.simulator.effects.
Effect`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from quadgs.errors import QuadgsError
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
    neutral : mapping of str to float
        The parameters whose default is not neutral, at the value that changes nothing: a
        calibration's finding that leaves one out gets this, not the default magnitude.
    """

    id: str
    summary: str
    doc: str
    params: Mapping[str, ParamSpec]
    apply: Apply
    neutral: Mapping[str, float] = field(default_factory=dict)


def param(
    default: float,
    unit: str,
    low: float,
    high: float,
    typical: tuple[float, float] | None,
    doc: str = "",
) -> ParamSpec:
    """A real-valued :class:`ParamSpec` (positional, to keep the definitions short)."""
    return ParamSpec(default, unit, False, low, high, typical, doc)


def motor_param(default: int, low: int, doc: str) -> ParamSpec:
    """A motor index 1..4 (``low`` 0: 0 for every motor)."""
    return ParamSpec(default, "motor", True, low, 4, None, doc)
