"""The search's swap step: a term that entered first and took a rival's place gives it back."""

from __future__ import annotations

import pytest
from sim_support import doublet_hover, fly_pilot, fly_standard_flight

from quadgs.analyzer.fit import Stack
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import library
from quadgs.analyzer.select import Base, _entering, _labels, _swapped, fit_candidate

DURATION_S = 45.0
LAG = "motor_lag (all motors)"


@pytest.fixture(scope="module")
def latency_flight(tmp_path_factory):
    """A 12 ms delay alone: a slower motor on all four arms gains a fifth of what it does."""
    path = tmp_path_factory.mktemp("swap") / "flight.csv"
    fly_pilot(path, doublet_hover, DURATION_S, seed=9, effects=["latency:s=0.012"])
    basis = Basis(load_flight(path))
    return basis, Stack(basis.channels)


def _locked_in(basis, stack):
    # The state a greedy round can leave: the motor lag in, the delay left out.
    by_label = {c.label: c for c in library()}
    lag = _entering(stack, basis, by_label[LAG], Base(stack, []), [])
    return by_label, [lag.term], [lag], [[]]


def test_a_stand_in_is_swapped_for_the_rival_it_kept_out(latency_flight):
    basis, stack = latency_flight
    by_label, terms, scores, ties = _locked_in(basis, stack)
    now = {"latency": fit_candidate(stack, basis, by_label["latency"], Base(stack, terms)).ic_gain}
    swap = _swapped(
        stack, basis, terms, scores, ties, {LAG: [by_label["latency"]]}, now, {_labels(terms)}
    )
    assert swap is not None
    new_terms, new_scores, new_ties = swap
    assert [t.cand.label for t in new_terms] == ["latency"]
    assert len(new_scores) == len(new_ties) == 1
    assert new_scores[0].accepted


def test_a_swap_never_returns_to_a_set_held_before(latency_flight):
    basis, stack = latency_flight
    by_label, terms, scores, ties = _locked_in(basis, stack)
    held = {_labels(terms), frozenset({"latency"})}
    assert (
        _swapped(stack, basis, terms, scores, ties, {LAG: [by_label["latency"]]}, {}, held) is None
    )


def test_the_trace_says_why_a_pair_was_refused(latency_flight):
    # A pair is tried only when its first candidate passes alone; the second's refusal on
    # top of it is what tells a pair that could not form (standard-set flight 15's pack and
    # ground effect) from one that was never tried.
    basis, stack = latency_flight
    by_label, terms, scores, ties = _locked_in(basis, stack)
    rivals = {LAG: [by_label["latency"], by_label["gyro_scale"]]}
    lines: list[str] = []
    _swapped(stack, basis, terms, scores, ties, rivals, {}, {_labels(terms)}, lines.append)
    (line,) = [x for x in lines if x.lstrip().startswith(f"swap for {LAG}")]
    assert "refused in pairs: gyro_scale on latency: " in line


@pytest.fixture(scope="module")
def scale_and_delay(tmp_path_factory):
    """Standard-set flight 23's script and start with its gyro scale (0.908) and latency
    (12 ms) alone, and the state its greedy rounds left: a lag on all four motors (a delay
    and a rate scale at once) in first, the latency profiled beside it at about half its
    delay."""
    effects = ["gyro_scale:x=0.9082,y=0.9082,z=0.9082", "latency:s=0.01225"]
    path = fly_standard_flight(tmp_path_factory.mktemp("scale") / "flight.csv", 23, effects, -114.0)
    basis = Basis(load_flight(path))
    stack = Stack(basis.channels)
    by_label = {c.label: c for c in library()}
    scores = []
    for label in (LAG, "latency"):
        scores.append(fit_candidate(stack, basis, by_label[label], [s.term for s in scores]))
    assert scores[1].term.theta < 9
    return basis, stack, by_label, scores


def test_a_motor_lag_leaves_once_the_delay_beside_it_is_re_profiled(scale_and_delay):
    # With the gyro scale in too, on the others as they were the lag kept a gain of
    # thousands and the flight named it; with the latency re-profiled without it the lag
    # is within 0.02 s of nominal and leaves.
    from quadgs.analyzer.select import _left_once_reprofiled

    basis, stack, by_label, scores = scale_and_delay
    scores = [
        *scores,
        fit_candidate(stack, basis, by_label["gyro_scale"], [s.term for s in scores]),
    ]
    terms = [s.term for s in scores]
    left = _left_once_reprofiled(stack, basis, terms, scores, [[], [], []], {_labels(terms)})
    assert left is not None
    new_terms, new_scores, new_ties = left
    assert [t.cand.label for t in new_terms] == ["latency", "gyro_scale"]
    assert 10 <= new_terms[0].theta <= 14
    assert len(new_scores) == len(new_ties) == 2


def test_a_swap_judges_the_rival_on_the_others_re_profiled(scale_and_delay):
    # The gyro scale on the latency as the lag bent it (5 ms) fitted 716 worse than the lag
    # in the criterion; on the latency re-profiled without the lag (11 ms) it fits better
    # than the lag (by 10, under the swap's margin of 25 on this flight alone).
    import re

    basis, stack, by_label, scores = scale_and_delay
    terms = [s.term for s in scores]
    now = {"gyro_scale": fit_candidate(stack, basis, by_label["gyro_scale"], terms).ic_gain}
    rivals = {LAG: [by_label["gyro_scale"]]}
    lines: list[str] = []
    _swapped(stack, basis, terms, scores, [[], []], rivals, now, {_labels(terms)}, lines.append)
    (line,) = [x for x in lines if x.lstrip().startswith(f"swap for {LAG}")]
    assert re.search(r"re-profiled \(latency at 1[0-4]\)", line), line
    margin = float(re.search(r"gyro_scale margin (-?[0-9]+)", line).group(1))
    assert margin > 0, line
