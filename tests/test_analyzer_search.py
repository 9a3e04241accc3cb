"""The stepwise search on a short flight with a strong and a weak effect on different channels."""

from __future__ import annotations

import pytest
from sim_support import doublet_hover

from quadgs.analyzer.fit import Stack
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import library
from quadgs.analyzer.scenarios import commands_for
from quadgs.analyzer.select import _backward, _checked_refit, fit_candidate
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate

DURATION_S = 45.0


@pytest.fixture(scope="module")
def weak_motor_flight(tmp_path_factory):
    """A motor 8 % weak (a chi-square gain of about 20 000, in the height and the gyros) and
    a field dipping 45 deg (about 100, in the compass)."""
    path = tmp_path_factory.mktemp("search") / "flight.csv"
    effects = ["motor_gain:motor=1,scale=0.92", "mag_inclination:deg=45"]
    simulate(
        commands_for(doublet_hover, DURATION_S), DURATION_S, seed=12, effects=parse_effects(effects)
    ).write_recording(path)
    return path


def test_the_joint_refit_drops_a_term_it_drives_to_a_size_no_vehicle_shows(weak_motor_flight):
    # Beside the dip, an inertia carries the weak motor's moment only at more than twice
    # the nominal: refitted jointly it must be checked again and leave.
    basis = Basis(load_flight(weak_motor_flight))
    stack = Stack(basis.channels)
    by_label = {c.label: c for c in library()}
    terms, scores = [], []
    for label in ("mag_inclination", "inertia"):
        s = fit_candidate(stack, basis, by_label[label], terms)
        terms.append(s.term)
        scores.append(s)
    kept, kept_scores, ties = _checked_refit(stack, basis, terms, scores, [[], []])
    assert [t.cand.label for t in kept] == ["mag_inclination"]
    assert len(kept_scores) == len(ties) == 1


def test_stand_ins_that_fail_together_leave_together(weak_motor_flight):
    # Beside the weak motor a centre-of-mass offset and an inertia gain nothing; each one
    # alone is then too small to report. A term stays when its removal leaves another
    # unphysical, but only another that stands on its own: these two leave, one by one.
    basis = Basis(load_flight(weak_motor_flight))
    stack = Stack(basis.channels)
    by_label = {c.label: c for c in library()}
    terms, scores = [], []
    for label in ("motor_gain (motor 1)", "com_offset", "inertia", "mag_inclination"):
        s = fit_candidate(stack, basis, by_label[label], terms)
        terms.append(s.term)
        scores.append(s)
    removed = _backward(stack, basis, terms, scores, [[] for _ in terms])
    assert sorted(removed) == ["com_offset", "inertia"]
    assert [t.cand.label for t in terms] == ["motor_gain (motor 1)", "mag_inclination"]
