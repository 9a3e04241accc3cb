"""The effects the nominal model leaves out (MODEL.md's last table): one module per id.

Each module ``quadgs/effects/<id>.py`` is the whole of one effect: its ``DEFINITION`` (the
simulator's :class:`~quadgs.simulator.effect_defs.EffectDef`: parameters with units and
ranges, documentation, how it changes the model vector), its candidate class(es) and its
``ANALYSIS`` (:class:`~quadgs.analyzer.effect_analysis.EffectAnalysis`: channels, excludes,
ties, experiment hints), joined as ``ENTRY``. This package sits above the analyzer's
candidate machinery, whose base classes the modules import, and below the analyzer modules
that work on the whole set (:mod:`quadgs.analyzer.registry`); the simulator takes the parsed
:class:`~quadgs.simulator.effects.Effect` objects, which carry their definition.

Where a new effect goes: a module here (its definition, candidates, analysis and entry), its
name in :data:`MODULES` (MODEL.md's order) and in :data:`TIE_ORDER`, its tests, and
``quadgs effects --markdown > docs/effects.md`` (a test fails while the page is stale).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import ModuleType

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry
from quadgs.effects import (
    accel_bias,
    accel_specific_force,
    battery_sag,
    blade_flapping,
    com_offset,
    compass_bias,
    compass_soft_iron,
    drag,
    ground_effect,
    gyro_bias_drift,
    gyro_scale,
    inertia,
    latency,
    mag_inclination,
    mass,
    motor_gain,
    motor_lag,
    rangefinder_bias,
    yaw_torque,
)
from quadgs.simulator.effects import Effect, EffectDef, build_effect, parse_spec

#: Every effect's module, in the order of MODEL.md's last table.
MODULES: tuple[ModuleType, ...] = (
    ground_effect,
    battery_sag,
    motor_gain,
    motor_lag,
    drag,
    accel_specific_force,
    mass,
    inertia,
    com_offset,
    gyro_bias_drift,
    gyro_scale,
    mag_inclination,
    compass_soft_iron,
    latency,
    yaw_torque,
    blade_flapping,
    accel_bias,
    compass_bias,
    rangefinder_bias,
)

#: The same modules in the analyzer's order of preference on an exact tie (the likelier
#: reading first).
TIE_ORDER: tuple[ModuleType, ...] = (
    battery_sag,
    ground_effect,
    mass,
    motor_gain,
    latency,
    motor_lag,
    yaw_torque,
    gyro_scale,
    inertia,
    com_offset,
    blade_flapping,
    gyro_bias_drift,
    accel_bias,
    accel_specific_force,
    drag,
    mag_inclination,
    compass_soft_iron,
    rangefinder_bias,
    compass_bias,
)

#: Every effect's entry (both halves), in MODEL.md's order.
ENTRIES: tuple[Entry, ...] = tuple(m.ENTRY for m in MODULES)
#: Every effect's analysis, in the analyzer's order of preference on an exact tie.
ANALYSES: tuple[EffectAnalysis, ...] = tuple(m.ENTRY.analysis for m in TIE_ORDER)
#: The simulator's registry: effect id -> its definition, in MODEL.md's order.
REGISTRY: Mapping[str, EffectDef] = {e.id: e.definition for e in ENTRIES}
#: Every effect id of MODEL.md's last table, in its order.
EFFECT_IDS: tuple[str, ...] = tuple(REGISTRY)


def parse_effect(text: str) -> Effect:
    """Parse ``id`` or ``id:name=value,...`` against :data:`REGISTRY` (see
    :func:`quadgs.simulator.effects.parse_spec`)."""
    return parse_spec(text, REGISTRY)


def parse_effects(specs: Iterable[str | Effect]) -> tuple[Effect, ...]:
    """Parse several specs (strings or :class:`Effect`), keeping their order."""
    return tuple(s if isinstance(s, Effect) else parse_effect(s) for s in specs)


def make_effect(effect_id: str, **params: float) -> Effect:
    """Build an :class:`Effect` from keyword parameters, checked like :func:`parse_effect`."""
    return build_effect(effect_id, params, REGISTRY)
