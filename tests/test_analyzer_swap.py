"""The search's swap step: a term that entered first and took a rival's place gives it back."""

from __future__ import annotations

import pytest
from sim_support import doublet_hover, fly_pilot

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
