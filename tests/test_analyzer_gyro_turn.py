"""A gyro scale against an inertia where the take-off turn reads the yaw gyro
(docs/analyzer.md, "The take-off turn tells a gyro scale from an inertia")."""

from __future__ import annotations

import numpy as np
import pytest
from sim_support import attitude_doublets_35s

from quadgs.analyzer import registry
from quadgs.analyzer.fit import Stack
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.nominal import ThesisTwin
from quadgs.analyzer.scenarios import commands_for
from quadgs.analyzer.select import TIE_CHI2, fit_candidate
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate
from quadgs.simulator.params import NOMINAL

DURATION_S = 35.0
#: Set down facing east: the controller turns the vehicle 90 deg to north at take-off.
HEADING_DEG = 90.0


def _margin(path, spec: str) -> tuple[float, dict[str, float]]:
    """Chi-square gain of the every-axis gyro scale less the inertia's, on the nominal model,
    and the gyro scale's parameters."""
    commands = commands_for(attitude_doublets_35s, DURATION_S)
    effects = parse_effects([spec])
    simulate(
        commands, DURATION_S, seed=40, effects=effects, heading_deg=HEADING_DEG
    ).write_recording(path)
    twin = ThesisTwin(NOMINAL)
    basis = twin.basis(load_flight(path, NOMINAL))
    cands = {c.label: c for c in twin.candidates(basis)}
    stack = Stack(basis.channels)
    gyro = fit_candidate(stack, basis, cands["gyro_scale"], [])
    inertia = fit_candidate(stack, basis, cands["inertia"], [])
    params, _ = gyro.term.cand.parameters(basis, gyro.term.theta, gyro.beta, gyro.se, 0.0)
    return gyro.chi2_gain - inertia.chi2_gain, params


@pytest.mark.parametrize(
    ("spec", "gyro_leads"),
    [("inertia:scale=1.12", False), ("gyro_scale:x=1.08,y=1.08,z=1.08", True)],
)
def test_the_take_off_turn_separates_a_gyro_scale_from_an_inertia(tmp_path, spec, gyro_leads):
    # In the roll and pitch rates the two are one column, and the accelerometers' view of
    # the tilt read the difference only to a few chi-square (+1.7 on the inertia's flight,
    # -0.4 on the gyro scale's): inside the tie margin, where the registry's preference
    # named the gyro scale. The yaw gyro, read against the compass over the 90 deg turn,
    # shows a gyro scale and not an inertia (-240 and +155).
    margin, params = _margin(tmp_path / "east.csv", spec)
    if gyro_leads:
        assert margin > 10 * TIE_CHI2
        assert params["z"] == pytest.approx(1.08, abs=0.02)
    else:
        assert margin < -5 * TIE_CHI2


def test_a_yaw_gyro_scale_beyond_a_gyros_errors_is_refused():
    # Standard-set flight 30 (no gyro scale) named a yaw gyro scale of 0.63 from the
    # heading error of its 57 deg take-off turn; the every-axis candidate refuses a scale
    # error over 25 %, and the yaw variant now does too (its size test reads no flight).
    yaw = next(c for c in registry.library() if c.label == "gyro_scale (z)")
    assert "not a gyro's" in yaw.implausible(None, 1.0, np.array([-0.37]), np.array([0.01]))
    assert not yaw.implausible(None, 1.0, np.array([0.12]), np.array([0.01]))
