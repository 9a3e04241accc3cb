"""The height and thrust candidates on short flights: what each models beyond the height."""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.analyzer.core import analyze
from quadgs.analyzer.scenarios import commands_for
from quadgs.simulator.batch import simulate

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
    simulate(commands, LOW_DOUBLETS_S, seed=12, effects=["ground_effect:k=2"]).write_recording(path)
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
