"""A candidate's scored fit after the round let go of its arrays: its numbers still read."""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.analyzer.fit import Stack
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import library
from quadgs.analyzer.scenarios import commands_for
from quadgs.analyzer.select import fit_candidate
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate


def _hover(t: float) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0) if t < 2.0 or t >= 28.0 else (0.0, 0.0, 0.4)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    path = tmp_path_factory.mktemp("scored") / "payload.csv"
    effects = parse_effects(["mass:delta_kg=0.05"])
    simulate(commands_for(_hover, 31.0), 31.0, seed=4, effects=effects).write_recording(path)
    basis = Basis(load_flight(path))
    stack = Stack(basis.channels)
    mass = next(c for c in library() if c.label == "mass")
    return stack, basis, mass


def test_a_dropped_fit_reads_its_plain_errors_and_a_kept_one_its_robust_ones(fitted):
    stack, basis, mass = fitted
    kept = fit_candidate(stack, basis, mass, [])
    robust = kept.se.copy()
    kept.fit.drop_arrays()
    # Read before the drop, the robust covariance stays.
    assert np.array_equal(kept.se, robust)
    dropped = fit_candidate(stack, basis, mass, [])
    dropped.fit.drop_arrays()
    # A round's untested fit, read later by a tie's plausibility check: the plain errors.
    plain = np.sqrt(np.diag(dropped.fit.cov)[dropped.first :])
    assert np.array_equal(dropped.se, plain)
    assert dropped.beta[0] == pytest.approx(kept.beta[0])
    assert dropped.se[0] != robust[0] and dropped.se[0] == pytest.approx(robust[0], rel=3.0)
