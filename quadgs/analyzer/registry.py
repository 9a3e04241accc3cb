"""The effect registry's analyzer half: per effect id, its candidates and how they are judged.

The simulator's half (:mod:`quadgs.simulator.effect_defs`) describes each effect and injects
it; an :class:`EffectAnalysis` here attaches to the same id what the analyzer knows: the
candidate(s) that look for it (classes in :mod:`quadgs.analyzer.effects`), the recorded
channels they read, what a flight must contain to reveal it, the effects it cannot be
accepted together with, and what it cannot be told apart from. :func:`entries` joins both
halves and refuses an id present in one of them only. ``docs/effects.md`` and ``quadgs
effects`` are rendered from the joined entries (:mod:`quadgs.analyzer.effects_doc`).

Where a new effect goes: after its simulator entry (see :mod:`quadgs.simulator.effect_defs`),
a candidate class in :mod:`quadgs.analyzer.effects` and an :class:`EffectAnalysis` in
:data:`ANALYSES`. The tuple's order is the analyzer's preference on an exact tie (the likelier
reading first); candidates sharing a column (``Candidate.shared_column``) follow the others.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cache

from quadgs.analyzer import experiments
from quadgs.analyzer.effects import (
    SOFT_IRON_MIN_SPAN_DEG,
    AccelBias,
    AccelSpecificForce,
    BatterySag,
    BladeFlapping,
    Candidate,
    ComOffset,
    CompassBias,
    CompassSoftIron,
    Drag,
    GroundEffect,
    GyroBiasDrift,
    GyroScale,
    GyroScaleZ,
    Inertia,
    InertiaZ,
    Latency,
    MagInclination,
    Mass,
    MotorGain,
    MotorLag,
    RangefinderOffset,
    YawTorque,
    heading_span_deg,
)
from quadgs.analyzer.experiments import Experiment
from quadgs.analyzer.model import Basis
from quadgs.simulator.effects import REGISTRY, EffectDef

#: The firmware whose telemetry the analyzer reads (the full profile; ``thesis`` sends only
#: height and W).
ANALYZED_FIRMWARE = ("v2",)


@dataclass(frozen=True)
class Tie:
    """Another effect this one can be mistaken for, and the flight that separates them.

    Attributes
    ----------
    other : str
        The other effect's id.
    experiment : callable
        Builds the :class:`~quadgs.analyzer.experiments.Experiment` that separates them.
    unrevealed : callable, optional
        ``unrevealed(basis) -> bool``: True when this flight cannot show the difference at
        all (the tie then holds whatever the fit gains); None: a tie only when the two
        candidates' gains come within the tie margin.
    """

    other: str
    experiment: Callable[[], Experiment]
    unrevealed: Callable[[Basis], bool] | None = None


@dataclass(frozen=True)
class EffectAnalysis:
    """What the analyzer knows about one effect id.

    Attributes
    ----------
    id : str
        The effect id (a key of :data:`quadgs.simulator.effects.REGISTRY`).
    candidates : callable
        Builds the effect's candidates (fresh objects: they are mutable dataclasses).
    channels : tuple of str
        The analysis channels the candidates' regressors touch (see
        :mod:`quadgs.analyzer.model`).
    reveals : str
        What in a flight reveals the effect, and when it cannot be seen.
    excludes : tuple of str
        Effect ids never accepted together with this one (they share their columns).
    preferred_over : tuple of str
        Effect ids this one leads when their gains come within the tie margin.
    variants_exclusive : bool
        At most one of the effect's variants is accepted.
    not_observable : str
        The part of the effect no recorded channel carries (reported, not tested).
    ties : tuple of Tie
        Effects it can be mistaken for, with the experiment that separates them (declared
        on one side of each pair; :func:`tie_between` looks both ways).
    minor_channels : tuple of str
        Channels of ``channels`` that carry a small part of the effect's gain: a later
        effect on them is not held to a fraction of this one's whole gain.
    """

    id: str
    candidates: Callable[[], list[Candidate]]
    channels: tuple[str, ...]
    reveals: str
    excludes: tuple[str, ...] = ()
    preferred_over: tuple[str, ...] = ()
    variants_exclusive: bool = False
    not_observable: str = ""
    ties: tuple[Tie, ...] = ()
    minor_channels: tuple[str, ...] = ()


def _no_turn(basis: Basis) -> bool:
    """The flight's heading spans too little for a heading-dependent compass error."""
    return heading_span_deg(basis) < SOFT_IRON_MIN_SPAN_DEG


_THRUST_HINT = (
    "a flight with long hovers at two heights and a height step separates ground effect, "
    "a constant mass and a battery ramp"
)
_MOMENT_HINT = (
    "a roll or pitch doublet with the accelerometer's view of the tilt would separate a "
    "gyro scale error from an inertia (or yaw-torque) difference; this flight cannot"
)
_LAG_HINT = (
    "sharp height steps or doublets separate a pure delay from a slower motor: a delay "
    "shifts every frequency, a lag rounds the fast ones"
)
_YAW_HINT = (
    "in the yaw rate a different K = K_M / K_T, a yaw gyro scale and a different Iz are "
    "one column; the heading (a gyro scale also tilts the gyro-integrated yaw against the "
    "compass) or a yaw command would separate them"
)
_YAW = "yaw_rate"


def _battery_sag() -> list[Candidate]:
    return [
        BatterySag("battery_sag", "time", ("rate_per_s",), "z", "time", _THRUST_HINT, "thrust"),
        BatterySag("battery_sag", "charge", ("per_charge",), "z", "energy", _THRUST_HINT, "thrust"),
    ]


def _ground_effect() -> list[Candidate]:
    return [GroundEffect("ground_effect", "", ("k",), "z", "height", _THRUST_HINT, "thrust")]


def _mass() -> list[Candidate]:
    return [Mass("mass", "", ("delta_kg",), "z", "time", _THRUST_HINT, "thrust")]


def _motor_gain() -> list[Candidate]:
    hint = (
        "a yaw-free height step loads each motor differently and separates one motor's "
        "gain from a centre-of-mass offset"
    )
    return [
        MotorGain(
            "motor_gain",
            f"motor {m}",
            ("scale",),
            "q" if m in (1, 3) else "p",
            "throttle",
            hint,
            "thrust",
            motor=m,
        )
        for m in (1, 2, 3, 4)
    ]


def _latency() -> list[Candidate]:
    return [
        Latency(
            "latency",
            "",
            (),
            "p",
            "throttle rate",
            _LAG_HINT,
            "timing",
            grid_values=[*range(2, 32, 2), *range(32, 84, 4)],
        )
    ]


def _motor_lag() -> list[Candidate]:
    every = MotorLag(
        "motor_lag",
        "all motors",
        (),
        "p",
        "throttle rate",
        _LAG_HINT,
        "timing",
        grid_values=[0.06, 0.09, 0.12, 0.14, 0.185, 0.21, 0.24, 0.28, 0.33, 0.40],
        motor=0,
    )
    return [every] + [
        MotorLag(
            "motor_lag",
            f"motor {m}",
            (),
            "p",
            "throttle rate",
            _LAG_HINT,
            "timing",
            grid_values=[0.08, 0.12, 0.19, 0.24, 0.32],
            motor=m,
        )
        for m in (1, 2, 3, 4)
    ]


def _yaw_torque() -> list[Candidate]:
    # Alone it is the likelier reading of a yaw-rate scale: first of the yaw column.
    return [
        YawTorque(
            "yaw_torque",
            "",
            ("k",),
            "r",
            "throttle",
            _YAW_HINT,
            "moment",
            shared_column=_YAW,
            # With a gyro scale or inertia error found on x and y, the yaw rate's scale is
            # read as that effect's z axis.
            excluded_by=("gyro_scale", "inertia"),
        )
    ]


def _gyro_scale() -> list[Candidate]:
    return [
        GyroScale("gyro_scale", "", ("x", "y", "z"), "p", "tilt", _MOMENT_HINT, "moment"),
        GyroScaleZ(
            "gyro_scale", "z", ("z",), "r", "throttle", _YAW_HINT, "moment", shared_column=_YAW
        ),
    ]


def _inertia() -> list[Candidate]:
    return [
        Inertia("inertia", "", ("ix", "iy", "iz"), "p", "tilt", _MOMENT_HINT, "moment"),
        InertiaZ("inertia", "z", ("iz",), "r", "throttle", _YAW_HINT, "moment", shared_column=_YAW),
    ]


def _com_offset() -> list[Candidate]:
    return [
        ComOffset(
            "com_offset",
            "",
            ("x", "y"),
            "q",
            "throttle",
            "a height step changes the total thrust and so a centre-of-mass offset's moment",
            "moment",
        )
    ]


def _blade_flapping() -> list[Candidate]:
    return [
        BladeFlapping(
            "blade_flapping",
            "",
            ("k_f",),
            "p",
            "tilt",
            "roll or pitch doublets change the speed quickly: they separate a moment against "
            "the velocity from a constant moment (centre of mass, a motor gain, a gyro drift) "
            "and from a moment scale (gyro scale, inertia)",
            "moment",
        )
    ]


def _gyro_bias_drift() -> list[Candidate]:
    return [
        GyroBiasDrift(
            "gyro_bias_drift",
            "",
            ("x", "y", "z"),
            "rest_p",
            "time",
            "rest on the floor before and after the flight pins a gyro drift",
            "gyro",
        )
    ]


def _accel_bias() -> list[Candidate]:
    return [
        AccelBias(
            "accel_bias",
            "",
            ("x", "y", "z"),
            "az",
            "time",
            "a rest on the floor (motors off) after the flight shows the x and y bias",
            "accel",
        )
    ]


def _accel_specific_force() -> list[Candidate]:
    return [
        AccelSpecificForce(
            "accel_specific_force",
            "",
            (),
            "ax",
            "throttle",
            "height steps make the thrust, and a specific-force reading, change",
            "accel",
        )
    ]


def _drag() -> list[Candidate]:
    return [
        Drag(
            "drag",
            "",
            (),
            "ax",
            "tilt",
            "roll and pitch doublets of a few seconds show how fast the accelerometer's tilt "
            "reading follows the gyros' (m / c); hovers cannot tell drag from none",
            "accel",
            grid_values=[1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.5, 8.0, 10.0, 13.0, 16.0],
        )
    ]


def _mag_inclination() -> list[Candidate]:
    return [
        MagInclination(
            "mag_inclination",
            "",
            ("tan_incl",),
            "heading",
            "tilt",
            "roll and pitch doublets tilt the compass and expose the dip",
            "compass",
        )
    ]


def _compass_soft_iron() -> list[Candidate]:
    return [
        CompassSoftIron(
            "compass_soft_iron",
            "",
            ("a", "b", "c", "d"),
            "heading_turn",
            "heading",
            "a slow yaw turn through all headings maps a heading-dependent error",
            "compass",
        )
    ]


def _rangefinder_bias() -> list[Candidate]:
    return [
        RangefinderOffset(
            "rangefinder_bias",
            "offset",
            ("b",),
            "rest_z",
            "height",
            "a hover at a height measured by other means would show the range finder's scale "
            "and an offset that reads low; the floor shows only an offset that reads high",
            "range",
        )
    ]


def _compass_bias() -> list[Candidate]:
    return [
        CompassBias(
            "compass_bias",
            "",
            ("deg",),
            "heading_rest",
            "heading",
            "a yaw turn (a take-off from a start facing away from north) separates a constant "
            "offset from a soft-iron error, which changes with heading; a known start heading "
            "separates it from a vehicle set down facing away from north",
            "compass",
        )
    ]


_RANGE_SCALE_NOT_OBSERVABLE = (
    "its scale s (its offset is tested at rest, where a reading high lifts the count off "
    "its clip): s shows only as the height channel's response against the modelled "
    "vertical acceleration, and the per-segment start height and rate absorb most of a "
    "height step: per flight s is known to about +-0.025 by least squares (whose t "
    "statistic spreads 1.6 times too wide on no-effect flights) and +-0.04 with "
    "instruments (biased by residual structure that even the setpoint alone picks up), "
    "too little for the few per cent a range finder errs by; an offset that reads low "
    "stays under the clip at rest and is absorbed by the free start heights in flight"
)

_GYRO = ("p", "q", "r")
_THRUST = ("z", "p", "q", "r")

#: Every effect's analysis, in the analyzer's order of preference on an exact tie.
ANALYSES: tuple[EffectAnalysis, ...] = (
    EffectAnalysis(
        "battery_sag",
        _battery_sag,
        _THRUST,
        "a thrust loss growing with time (or charge drawn) in the height channel: needs "
        "a flight long enough to lose about 1 % of thrust",
        variants_exclusive=True,
    ),
    EffectAnalysis(
        "ground_effect",
        _ground_effect,
        ("z", "p", "q"),
        "extra thrust below about 0.7 m in the height channel: needs time near the floor "
        "(take-off, landing, a low hover)",
        # The roll and pitch moments of the gain are a nuisance column: the strength is
        # read from the height, and its gain there is the floor of later height effects.
        minor_channels=("p", "q"),
    ),
    EffectAnalysis(
        "mass",
        _mass,
        ("z",),
        "a constant (or from one moment on) thrust deficit in the height channel",
    ),
    EffectAnalysis(
        "motor_gain",
        _motor_gain,
        _THRUST,
        "one motor's thrust off: a moment that scales with that motor's thrust",
        ties=(Tie("com_offset", experiments.height_steps),),
    ),
    EffectAnalysis(
        "latency",
        _latency,
        _THRUST,
        "a delayed response to every write: needs changing commands (steps, doublets) or "
        "the controller's own activity",
        ties=(Tie("motor_lag", experiments.timing_doublets),),
    ),
    EffectAnalysis(
        "motor_lag",
        _motor_lag,
        _THRUST,
        "a slower (or faster) rotor response: needs fast changes of the widths",
    ),
    EffectAnalysis(
        "yaw_torque",
        _yaw_torque,
        ("r",),
        "the yaw rate's answer to the motors' yaw moment, found by instrumental variables "
        "(no yaw command exists)",
    ),
    EffectAnalysis(
        "gyro_scale",
        _gyro_scale,
        ("p", "q", "r", "ax", "ay"),
        "the gyro-integrated tilt against the accelerometers' view of it: needs roll or "
        "pitch motion",
        excludes=("inertia",),
        preferred_over=("inertia",),
        ties=(Tie("inertia", experiments.attitude_doublets),),
    ),
    EffectAnalysis(
        "inertia",
        _inertia,
        _GYRO,
        "the angular response to the motors' moments: needs roll or pitch motion",
        excludes=("gyro_scale",),
    ),
    EffectAnalysis(
        "com_offset",
        _com_offset,
        ("p", "q"),
        "a constant moment that scales with the total thrust",
    ),
    EffectAnalysis(
        "blade_flapping",
        _blade_flapping,
        ("p", "q"),
        "a moment against the horizontal velocity: needs roll or pitch doublets",
    ),
    EffectAnalysis(
        "gyro_bias_drift",
        _gyro_bias_drift,
        ("ax", "ay", "rest_p", "rest_q", "heading", "heading_turn"),
        "the landed gyros' reading after the flight, or the tilt drift the accelerometers "
        "see in flight; the yaw axis from the compass, which the gyro-integrated yaw leaves "
        "behind by the ramp's integral",
        # The floor of a later effect is 1 % of an accepted one's whole gain on shared
        # channels, and this gain is mostly the landed gyros' (a drift of 0.2 deg/s per s
        # gains ~10^4 there, its bend in the heading a few hundred), which would bar a
        # field's dip from the compass.
        minor_channels=("heading", "heading_turn"),
    ),
    EffectAnalysis(
        "accel_bias",
        _accel_bias,
        ("az", "rest_ax", "rest_ay", "rest_az"),
        "the accelerometer at rest after the flight, and z in flight",
    ),
    EffectAnalysis(
        "accel_specific_force",
        _accel_specific_force,
        ("ax", "ay", "az"),
        "the accelerometers' x and y reading no tilt and z reading thrust over mass",
        excludes=("drag",),
    ),
    EffectAnalysis(
        "drag",
        _drag,
        ("ax", "ay", "az"),
        "the accelerometers' tilt reading lagging the gyros' by m / c: needs roll or pitch "
        "doublets",
        excludes=("accel_specific_force",),
    ),
    EffectAnalysis(
        "mag_inclination",
        _mag_inclination,
        ("heading",),
        "a heading error that follows the tilt: needs roll or pitch motion",
    ),
    EffectAnalysis(
        "compass_soft_iron",
        _compass_soft_iron,
        ("heading", "heading_turn"),
        "a heading error that changes with heading: needs a yaw turn of at least 30 deg (a "
        "start facing away from north gives one at take-off); from a north start without a "
        "turn it is a constant offset, compass_bias's signature",
    ),
    EffectAnalysis(
        "rangefinder_bias",
        _rangefinder_bias,
        ("rest_z",),
        "the range at rest on the floor, when it reads high",
        not_observable=_RANGE_SCALE_NOT_OBSERVABLE,
    ),
    EffectAnalysis(
        "compass_bias",
        _compass_bias,
        ("heading_rest",),
        "the heading at rest before take-off, against north or the heading the pilot declares "
        "with quadgs analyze --set-down-heading",
        ties=(Tie("compass_soft_iron", experiments.take_off_turn, _no_turn),),
    ),
)

#: Effects judged only on a vehicle identified from its log, whose candidates
#: :func:`quadgs.analyzer.identified_effects.identified_candidates` builds from the flight
#: (one per motor of the log, a mass change only against a reference flight). Its battery
#: sag, ground effect and drag share the thesis entries' ids. No thesis-simulator half.
IDENTIFIED_ONLY: tuple[EffectAnalysis, ...] = (
    EffectAnalysis(
        "weak_motor",
        list,
        ("moment_roll", "moment_pitch", "moment_yaw"),
        "a mean moment along one motor's arm and of its spin direction, from the start or "
        "from a moment on",
        variants_exclusive=True,
    ),
    EffectAnalysis(
        "mass_change",
        list,
        ("thrust",),
        "thrust per command against a reference flight of the same vehicle",
    ),
)

#: effect id -> its analysis (the thesis twin's, then the identified vehicle's own).
BY_ID: Mapping[str, EffectAnalysis] = {a.id: a for a in (*ANALYSES, *IDENTIFIED_ONLY)}
#: The thesis twin's effects only: the ids the thesis simulator's registry must match.
THESIS_BY_ID: Mapping[str, EffectAnalysis] = {a.id: a for a in ANALYSES}


@dataclass(frozen=True)
class Entry:
    """One effect as the registry knows it: the simulator's and the analyzer's halves."""

    definition: EffectDef
    analysis: EffectAnalysis

    @property
    def id(self) -> str:
        """The effect id."""
        return self.definition.id


class RegistryError(RuntimeError):
    """The two halves of the registry disagree (a programming error, caught by a test)."""


def check(
    simulator: Mapping[str, EffectDef] = REGISTRY,
    analyses: Mapping[str, EffectAnalysis] = THESIS_BY_ID,
) -> None:
    """Refuse ids on one side only and references to unknown ids.

    Raises
    ------
    RegistryError
        Naming every id that is missing and on which side.
    """
    problems = []
    for i in simulator.keys() - analyses.keys():
        problems.append(f"{i!r} has a simulator entry but no analysis")
    for i in analyses.keys() - simulator.keys():
        problems.append(f"{i!r} has an analysis but no simulator entry")
    for a in analyses.values():
        refs = (*a.excludes, *a.preferred_over, *(t.other for t in a.ties))
        refs += tuple(x for c in a.candidates() for x in c.excluded_by)
        problems += [f"{a.id!r} refers to unknown effect {r!r}" for r in refs if r not in simulator]
        problems += [
            f"{a.id!r} builds a candidate for {c.effect!r}"
            for c in a.candidates()
            if c.effect != a.id
        ]
    if problems:
        raise RegistryError("effect registry: " + "; ".join(sorted(problems)))


@cache
def entries() -> tuple[Entry, ...]:
    """Every effect, both halves joined, in MODEL.md's order (checked by :func:`check`)."""
    check()
    return tuple(Entry(REGISTRY[i], BY_ID[i]) for i in REGISTRY)


def library() -> list[Candidate]:
    """Every candidate, in the order that breaks exact ties (the likelier reading first)."""
    check()
    every = [c for a in ANALYSES for c in a.candidates()]
    return [c for c in every if not c.shared_column] + [c for c in every if c.shared_column]


def conflicts(cand: Candidate, accepted: Candidate) -> bool:
    """True if ``cand`` may not join a model that already holds ``accepted``."""
    if cand.shared_column and cand.shared_column == accepted.shared_column:
        return True
    if accepted.effect in cand.excluded_by:
        return True
    if accepted.effect == cand.effect:
        return accepted.variant == cand.variant or BY_ID[cand.effect].variants_exclusive
    return (
        accepted.effect in BY_ID[cand.effect].excludes
        or cand.effect in BY_ID[accepted.effect].excludes
    )


def preferences() -> list[tuple[str, str]]:
    """(leader, other) pairs: within the tie margin the leader goes first."""
    return [(a.id, o) for a in ANALYSES for o in a.preferred_over]


def tie_between(a: str, b: str) -> Tie | None:
    """The declared tie between effects ``a`` and ``b`` (either side), or None."""
    for x, y in ((a, b), (b, a)):
        for tie in BY_ID[x].ties if x in BY_ID else ():
            if tie.other == y:
                return tie
    return None


def not_observable() -> dict[str, str]:
    """effect id -> the part of it no recorded channel carries."""
    return {a.id: a.not_observable for a in ANALYSES if a.not_observable}
