"""What the analyzer knows about one effect, and the entry that joins it to the simulator's.

Each module of :mod:`quadgs.effects` builds an :class:`EffectAnalysis` beside its candidate
classes: the candidates that look for the effect, the recorded channels they read, what a
flight must contain to reveal it, the effects it cannot be accepted together with, and what
it cannot be told apart from (:class:`Tie`). An :class:`Entry` holds that and the
simulator's :class:`~quadgs.simulator.effect_defs.EffectDef` under one id. The functions
that work on the whole set (the library, conflicts, ties) are in
:mod:`quadgs.analyzer.registry`, above :mod:`quadgs.effects`; the hints and channel sets
several effects share are here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from quadgs.analyzer.effects import Candidate
from quadgs.analyzer.experiments import Experiment
from quadgs.analyzer.model import Basis
from quadgs.simulator.effect_defs import EffectDef

CandidateT = TypeVar("CandidateT", bound=Candidate)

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
class Unmeasured:
    """A part of an effect one flight cannot measure, said as a tie.

    Attributes
    ----------
    effects : tuple of (str, str)
        The effect's candidate label and the other explanation the flight reads the same
        (another effect, or a fact of the flight such as the set-down heading).
    reason : str
        One sentence, with this flight's numbers: what reads the same and what would read it.
    experiment : callable
        Builds the :class:`~quadgs.analyzer.experiments.Experiment` that would measure it.
    beside_finding : bool
        Whether a finding of the candidate still leaves the tie (a compass offset read on an
        assumed set-down heading does); False: a finding means the flight measured it.
    """

    effects: tuple[str, str]
    reason: str
    experiment: Callable[[], Experiment]
    beside_finding: bool = True


@dataclass(frozen=True)
class EffectAnalysis:
    """What the analyzer knows about one effect id.

    Attributes
    ----------
    id : str
        The effect id (its module's name in :mod:`quadgs.effects`).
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
    variant_channels : tuple of (str, tuple of str)
        ``(variant, channels)`` for variants that read only part of ``channels`` (the range
        finder's offset at rest, its scale in flight): the floor of later effects and the
        ties of :mod:`quadgs.analyzer.select` then go by the variant's own channels.
    unmeasured : callable, optional
        ``unmeasured(basis) -> Unmeasured | None``: what of the effect this flight cannot
        measure whatever the fit (a compass offset beside an undeclared set-down heading),
        stated in the result's ``ties`` with the experiment that would read it.
    unmeasured_when : str
        When ``unmeasured`` states it, in words for docs/effects.md.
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
    variant_channels: tuple[tuple[str, tuple[str, ...]], ...] = ()
    unmeasured: Callable[[Basis], Unmeasured | None] | None = None
    unmeasured_when: str = ""

    def channels_of(self, variant: str) -> tuple[str, ...]:
        """The channels the candidate ``variant`` reads (the effect's when not declared)."""
        return dict(self.variant_channels).get(variant, self.channels)


class RegistryError(RuntimeError):
    """The registry's halves disagree (a programming error, caught by a test)."""


@dataclass(frozen=True)
class Entry:
    """One effect as the registry knows it: the simulator's and the analyzer's halves.

    Raises
    ------
    RegistryError
        When the two halves name different ids.
    """

    definition: EffectDef
    analysis: EffectAnalysis

    def __post_init__(self) -> None:
        if self.definition.id != self.analysis.id:
            raise RegistryError(
                f"effect registry: simulator half {self.definition.id!r} joined to the "
                f"analysis of {self.analysis.id!r}"
            )

    @property
    def id(self) -> str:
        """The effect id."""
        return self.definition.id


#: The thrust effects' separating flight (battery sag, ground effect, mass).
THRUST_HINT = (
    "a flight with long hovers at two heights and a height step separates ground effect, "
    "a constant mass and a battery ramp"
)
#: What separates a gyro scale error from an inertia difference.
MOMENT_HINT = (
    "a roll or pitch doublet with the accelerometer's view of the tilt would separate a "
    "gyro scale error from an inertia (or yaw-torque) difference; this flight cannot"
)
#: What separates a delay from a motor lag.
LAG_HINT = (
    "sharp height steps or doublets separate a pure delay from a slower motor: a delay "
    "shifts every frequency, a lag rounds the fast ones"
)
#: The yaw column's three readings and what would separate them.
YAW_HINT = (
    "in the yaw rate a different K = K_M / K_T, a yaw gyro scale and a different Iz are "
    "one column; the heading separates the gyro scale (it also turns the gyro-integrated "
    "yaw against the compass), while K and Iz stay one ratio K / Iz in any yaw manoeuvre: "
    "a bench measurement of either splits them"
)
#: The ``shared_column`` of the yaw rate's scale (yaw torque, the z axes of gyro scale and
#: inertia): at most one of them is accepted.
YAW_COLUMN = "yaw_rate"


def yaw_column_candidate(
    cls: type[CandidateT],
    effect: str,
    variant: str,
    coef_names: tuple[str, ...],
    excluded_by: tuple[str, ...],
) -> CandidateT:
    """A candidate of class ``cls`` on the yaw rate's scale (:data:`YAW_COLUMN`): read on
    the yaw gyro over the throttle, with :data:`YAW_HINT`, in the moment family."""
    return cls(
        effect,
        variant,
        coef_names,
        "r",
        "throttle",
        YAW_HINT,
        "moment",
        shared_column=YAW_COLUMN,
        excluded_by=excluded_by,
    )


#: The channels a thrust perturbation reaches: height and the three gyros.
THRUST_CHANNELS = ("z", "p", "q", "r")
