"""The effect registry as a whole: the functions that work on every effect's entry.

Each effect is one module of :mod:`quadgs.effects` (its simulator definition, its candidates
and its :class:`~quadgs.analyzer.effect_analysis.EffectAnalysis`). This module sits above
that package and answers for the whole set: :func:`check` refuses an id present on one side
only or a reference to an unknown id, :func:`library` lists every candidate in the order that
breaks exact ties, :func:`conflicts`, :func:`preferences`, :func:`tie_between` and
:func:`not_observable` read the entries' declarations. ``docs/effects.md`` and ``quadgs
effects`` are rendered from :func:`entries` (:mod:`quadgs.analyzer.effects_doc`).

The analyses' order (:data:`quadgs.effects.TIE_ORDER`) is the analyzer's preference on an
exact tie (the likelier reading first); candidates sharing a column
(``Candidate.shared_column``) follow the others.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry, RegistryError, Tie
from quadgs.analyzer.effects import Candidate
from quadgs.effects import ANALYSES, ENTRIES, REGISTRY
from quadgs.simulator.effects import EffectDef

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
    return ENTRIES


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
    if cand.conflicts_with(accepted) or accepted.conflicts_with(cand):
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
