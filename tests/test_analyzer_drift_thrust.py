"""A drifting gyro's thrust loss: the tilt the firmware's estimate lags by, on short flights."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_support import doublet_hover

from quadgs.analyzer.core import analyze
from quadgs.analyzer.fit import Stack
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import GRID_S, Basis
from quadgs.analyzer.scenarios import commands_for
from quadgs.analyzer.select import fit_candidate
from quadgs.effects import parse_effects
from quadgs.effects.accel_specific_force import _candidates as specific_force_candidates
from quadgs.effects.drag import _candidates as drag_candidates
from quadgs.effects.gyro_bias_drift import _candidates, drag_lowpass
from quadgs.simulator.batch import simulate
from quadgs.simulator.scripts import Script, Segment

DURATION_S = 60.0
DRIFT = "gyro_bias_drift:x=0.2,y=0.5,z=0.1"


def _flight(path, effects: list[str]):
    """Height steps, pitch doublets and a hover, landed for the last 9 s."""
    land_s = DURATION_S - 9.0
    script = Script(
        DURATION_S,
        (
            Segment("ground", 0.0, 3.0),
            Segment("steps", 3.0, 0.5 * land_s, (0.3, 0.5, 0.4)),
            Segment("pitch_doublets", 0.5 * land_s, 0.75 * land_s, (0.4,), math.radians(6), 1.2),
            Segment("hover", 0.75 * land_s, land_s, (0.45,)),
            Segment("ground", land_s, DURATION_S),
        ),
    )
    commands = list(script.commands())
    simulate(commands, DURATION_S, seed=3, effects=parse_effects(effects)).write_recording(path)
    return analyze(path, closed_loop=False)


@pytest.mark.timeout(300)
def test_a_drifting_gyro_s_tilt_lag_is_not_read_as_a_sagging_pack(tmp_path):
    # The controller levels the firmware's estimate, which lags a ramping gyro by
    # T b t / (K g): the vehicle flies tilted by that (12 deg in pitch by 50 s here) and
    # lifts cos of it of its thrust, a loss growing as t^2 that the nominal height model,
    # projecting the thrust with the estimated tilt, misses. Without the drift's own height
    # column a sagging pack took it.
    result = _flight(tmp_path / "drift.csv", [DRIFT])
    assert result.verdict == ["gyro_bias_drift"]
    (drift,) = result.findings
    assert drift.parameters["y"] == pytest.approx(0.5, rel=0.05)
    assert drift.parameters["x"] == pytest.approx(0.2, rel=0.05)


@pytest.mark.timeout(300)
def test_a_sagging_pack_is_still_named_beside_a_drifting_gyro(tmp_path):
    result = _flight(tmp_path / "both.csv", [DRIFT, "battery_sag:rate_per_s=0.0003"])
    assert sorted(result.verdict) == ["battery_sag", "gyro_bias_drift"]
    sag = next(f for f in result.findings if f.effect == "battery_sag")
    # 3.1 % of the thrust lost by the 51 s landing (0.0003 per second of rotor speed).
    assert sag.parameters["_thrust_loss_at_end"] == pytest.approx(0.031, rel=0.25)


def _drift_beside_drag(tmp_path):
    """45 s of doublets with gyro ramps of 0.5 and -0.4 deg/s per s beside a drag of 0.3:
    the basis, its stack and the drift's candidate."""
    path = tmp_path / "flight.csv"
    effects = parse_effects(["gyro_bias_drift:x=0.5,y=-0.4,z=0", "drag:c=0.3"])
    simulate(commands_for(doublet_hover, 45.0), 45.0, seed=7, effects=effects).write_recording(path)
    basis = Basis(load_flight(path))
    (drift,) = _candidates()
    return basis, Stack(basis.channels), drift


def test_a_drifting_gyro_on_a_vehicle_with_drag_lifts_it_and_is_read_at_its_ramps(tmp_path):
    # Drag acts along the tilted body: a vehicle the drift tilts is driven until the drag
    # balances the thrust's horizontal part, and the drag then lifts it (1 / cos of the
    # tilt, not cos). Read as a loss, the drift's height column pulled its ramps 2-4 % low
    # and left a "thrust grows" residual a payload stood in for (standard-set flight 24:
    # a -27 g mass). Profiled over the drag rate, the ramps come out within 1 %.
    basis, stack, drift = _drift_beside_drag(tmp_path)
    scored = fit_candidate(stack, basis, drift, [])
    params, _ = drift.parameters(basis, scored.term.theta, scored.beta, scored.se, 0.0)
    assert params["x"] == pytest.approx(0.5, rel=0.01)
    assert params["y"] == pytest.approx(-0.4, rel=0.01)


def test_a_drag_beside_a_drifting_gyro_reads_its_time_constant_and_beats_a_bare_specific_force(
    tmp_path,
):
    # A drag's accelerometer reads the tilt low-passed with m / c. Low-passed from the tilt
    # reference, which a ramping gyro carries tens of degrees off (the landed gyros, not the
    # accelerometers, carry the drift's evidence), the reading ran to the grid's longest
    # time constant and gained 142 less than accel_specific_force, whose zero reading takes
    # any reference error (standard-set flight 24). From the debiased gyros' tilt it reads
    # m / c and wins.
    basis, stack, drift = _drift_beside_drag(tmp_path)
    accepted = [fit_candidate(stack, basis, drift, []).term]
    (drag,) = drag_candidates()
    (specific_force,) = specific_force_candidates()
    with_drag = fit_candidate(stack, basis, drag, accepted)
    without = fit_candidate(stack, basis, specific_force, accepted)
    params, _ = drag.parameters(basis, with_drag.term.theta, with_drag.beta, with_drag.se, 0.0)
    assert params["c"] == pytest.approx(0.3, rel=0.2)
    assert with_drag.ic_gain > without.ic_gain


def test_the_drifts_drag_lowpass_runs_in_seconds_on_the_replay_grid():
    # The drift's height column follows the tilt with the drag's time constant m / c; the
    # filter runs on the 1 ms replay grid (it had used the 20 ms control tick, so every drag
    # rate of the profile acted 20 times too fast).
    step = np.ones(round(6.0 / GRID_S))
    step[0] = 0.0
    low = drag_lowpass(step, 1.0 / 3.0)
    at_3_s = low[round(3.0 / GRID_S)]
    assert at_3_s == pytest.approx(1.0 - math.exp(-1.0), abs=0.01)
    assert not drag_lowpass(step, 0.0).any()
