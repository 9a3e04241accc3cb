"""A flight set down at a given heading: the compass reads it, the v2 LQR turns to north."""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.analyzer.scenarios import commands_for
from quadgs.simulator.batch import SimulationError, simulate

DURATION_S = 8.0


def _schedule(t: float) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0) if t < 2.0 else (0.0, 0.0, 0.4)


@pytest.fixture(scope="module")
def commands():
    return commands_for(_schedule, DURATION_S)


def test_a_start_facing_east_reads_east_then_turns_north(commands):
    result = simulate(commands, DURATION_S, seed=3, truth=True, heading_deg=90.0)
    psi_deg = np.degrees(result.truth["psi"])
    assert psi_deg[0] == pytest.approx(90.0, abs=1e-9)
    # The HMC6352 counts the other way round: (-psi) mod 360, whole degrees in the log.
    at_rest = result.t_s < 0.9
    heading = result.telemetry["heading"][at_rest]
    heading = heading[np.isfinite(heading)]
    assert np.median(heading) == pytest.approx(270.0, abs=3.0)
    # The LQR's gain on the absolute yaw estimate turns it to north at take-off.
    assert abs(psi_deg[-1]) < 10.0
    assert result.meta()["heading_deg"] == 90.0


def test_the_default_start_faces_north_and_is_unchanged(commands):
    default = simulate(commands, 3.0, seed=3, truth=True)
    north = simulate(commands, 3.0, seed=3, truth=True, heading_deg=0.0)
    np.testing.assert_array_equal(default.telemetry_raw, north.telemetry_raw)
    np.testing.assert_array_equal(default.state, north.state)
    assert np.degrees(np.abs(default.truth["psi"][0])) == 0.0
    assert "heading_deg" not in default.meta()


def test_a_heading_that_is_not_a_number_is_refused(commands):
    with pytest.raises(SimulationError, match="heading must be a finite number"):
        simulate(commands, 3.0, heading_deg=float("nan"))
