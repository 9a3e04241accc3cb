"""Soft iron against what other errors make of the compass channels."""

from __future__ import annotations

from sim_support import doublet_hover

from quadgs.analyzer.fit import Stack
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import library
from quadgs.analyzer.scenarios import commands_for
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate


def test_soft_iron_in_flight_is_read_at_the_gyros_yaw_not_the_compass_fused_heading(tmp_path):
    # In flight the v2 LQR holds north and the harmonics are an offset and a line in the few
    # degrees the heading wobbles by. Read at the EKF's prior heading, which has fused every
    # earlier compass reading, the compass's own error read itself: beside a 45 deg dip on a
    # north start (no turn, nothing else) they gained a chi-square of 98 at a = -42 deg
    # (refused only because the heading spans 10 deg; on standard-set flight 1, beside a
    # start at 114 deg, 188 at a = -28 deg). Read at the gyro's yaw they gain 12.
    from quadgs.analyzer.select import IC_MIN, fit_candidate

    path = tmp_path / "flight.csv"
    simulate(
        commands_for(doublet_hover, 60.0),
        60.0,
        seed=3,
        effects=parse_effects(["mag_inclination:deg=45"]),
    ).write_recording(path)
    basis = Basis(load_flight(path))
    stack = Stack(basis.channels)
    by_label = {c.label: c for c in library()}
    dip = fit_candidate(stack, basis, by_label["mag_inclination"], [])
    scored = fit_candidate(stack, basis, by_label["compass_soft_iron"], [dip.term])
    assert scored.ic_gain < IC_MIN, (scored.chi2_gain, scored.beta)
