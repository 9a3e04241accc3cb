"""The height and thrust candidates on short flights: what each models beyond the height."""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.analyzer.core import analyze
from quadgs.analyzer.flight import load_flight, runs
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import library
from quadgs.analyzer.scenarios import commands_for
from quadgs.analyzer.select import _same_residual
from quadgs.effects import parse_effects
from quadgs.effects.mass import Mass
from quadgs.simulator.batch import simulate
from quadgs.simulator.params import NOMINAL
from quadgs.simulator.scripts import Script, Segment

LOW_DOUBLETS_S = 30.0


def _low_doublets(t: float) -> tuple[float, float, float]:
    """6 deg roll and pitch doublets, alternately at 0.18 m and 0.45 m for 8 s each."""
    if t < 2.0 or t >= LOW_DOUBLETS_S - 4.0:
        return 0.0, 0.0, 0.0
    height_m = 0.18 if (t // 8.0) % 2 == 0 else 0.45
    phase_s = t % 4.0
    amp_rad = float(np.radians(6.0))
    value = amp_rad if 1.0 <= phase_s < 1.8 else (-amp_rad if 1.8 <= phase_s < 2.6 else 0.0)
    return (value, 0.0, height_m) if int(t // 4.0) % 2 == 0 else (0.0, value, height_m)


@pytest.mark.timeout(600)
def test_the_ground_effect_explains_its_roll_and_pitch_moments_on_held_out_time(tmp_path):
    # Near the floor each rotor's gain scales its share of the control moment and the lower
    # rotor of a tilted vehicle lifts more. A candidate that models only the height leaves
    # those moments to an inertia or a centre-of-mass offset stand-in.
    path = tmp_path / "low.csv"
    commands = commands_for(_low_doublets, LOW_DOUBLETS_S)
    effects = parse_effects(["ground_effect:k=2"])
    simulate(commands, LOW_DOUBLETS_S, seed=12, effects=effects).write_recording(path)
    result = analyze(path, closed_loop=False)
    assert result.verdict == ["ground_effect"]
    (finding,) = result.findings
    assert finding.parameters["k"] == pytest.approx(2.0, rel=0.1)
    # Measured: q 0.113 -> 0.091 rad/s^2 and p 0.082 -> 0.072 on held-out blocks.
    for axis in ("p", "q"):
        assert finding.fit_after[axis] < 0.93 * finding.fit_before[axis], axis
    assert not [
        u for u in result.unexplained if u["channel"] in ("p", "q") and u["variable"] == "height"
    ]


@pytest.mark.timeout(300)
def test_a_payload_changes_only_while_the_vehicle_sits_on_the_floor(tmp_path):
    # A mass step free to fall anywhere in flight stood in for a weak motor's or a gyro
    # error's thrust deficit over part of the multi-effect flights: it is offered only at
    # the take-off that follows a landing.
    script = Script(
        48.0,
        (
            Segment("ground", 0.0, 2.5),
            Segment("hover", 2.5, 18.0, (0.4,)),
            Segment("ground", 18.0, 27.0),
            Segment("hover", 27.0, 40.0, (0.5,)),
            Segment("ground", 40.0, 48.0),
        ),
    )
    path = tmp_path / "hops.csv"
    simulate(list(script.commands()), script.duration_s, seed=5).write_recording(path)
    basis = Basis(load_flight(path, NOMINAL), NOMINAL)
    assert len(runs(basis.flight.airborne)) == 2
    grid = Mass("mass").grid(basis)
    assert grid[0] is None
    (change_s,) = grid[1:]
    assert 27.0 < change_s < 31.0


def test_a_tie_needs_a_residual_both_effects_explain():
    # Seen on the multi set: a range offset at rest "tied" with a slower motor, a
    # specific-force accelerometer with a ground effect, because their gains came within
    # the margin; neither can stand for the other, and the experiment named was useless.
    offset, scale = (c for c in library() if c.effect == "rangefinder_bias")
    (lag,) = (c for c in library() if c.label == "motor_lag (all motors)")
    assert not _same_residual(offset, lag)
    assert _same_residual(scale, lag)  # the scale is read in flight, as a lag is
    assert not _same_residual("accel_specific_force", "ground_effect")
    assert not _same_residual("mag_inclination", "mass")
    assert _same_residual("motor_gain", "com_offset")
    assert _same_residual("inertia", "ground_effect")  # its moments: a minor channel
    # Declared in the registry: the compass at rest against its error at the turn.
    assert _same_residual("compass_bias", "compass_soft_iron")
