"""Random command scripts (quadgs.simulator.scripts): v2 ranges, and flights that fly."""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.protocol.uplink import MOTORS_ARM, Var, value_to_d, value_to_height_ref
from quadgs.simulator.batch import simulate
from quadgs.simulator.scripts import HEIGHT_RANGE_M, random_script

SEEDS = range(12)


def test_the_same_generator_state_gives_the_same_script_and_others_differ():
    a = random_script(np.random.default_rng(7))
    b = random_script(np.random.default_rng(7))
    c = random_script(np.random.default_rng(8))
    assert a == b
    assert a.commands() == b.commands()
    assert a != c


@pytest.mark.parametrize("seed", SEEDS)
def test_commands_stay_in_the_v2_ranges_and_keep_the_heartbeat(seed):
    script = random_script(np.random.default_rng(seed))
    assert 90.0 <= script.duration_s <= 200.0
    cmds = script.commands()
    heights = [value_to_height_ref(c.value) for c in cmds if c.var == Var.HEIGHT]
    angles = [abs(value_to_d(c.value)) for c in cmds if c.var in (Var.ROLL, Var.PITCH)]
    flying = [h for h in heights if h > 0.01]
    assert min(flying) >= HEIGHT_RANGE_M[0] - 0.01 and max(flying) <= HEIGHT_RANGE_M[1] + 0.01
    assert max(angles) <= 10.0  # the stick's +-10 deg
    assert all(c.var in (Var.ROLL, Var.PITCH, Var.HEIGHT, Var.HEARTBEAT, Var.MOTORS) for c in cmds)
    # Every take-off is preceded by an ARM with the stick down (h_ref <= 0.05 m).
    arms = [c for c in cmds if c.var == Var.MOTORS]
    assert all(c.value == MOTORS_ARM for c in arms)
    assert len(arms) == len(script.take_offs_s) >= 1
    for arm, t_up in zip(arms, script.take_offs_s, strict=True):
        assert arm.t_s < t_up
        before = [c for c in cmds if c.var == Var.HEIGHT and c.t_s <= arm.t_s]
        assert value_to_height_ref(before[-1].value) <= 0.05
    # No gap of a second without a packet once armed: the failsafe must never fire.
    times = np.array([c.t_s for c in cmds if c.t_s >= arms[0].t_s])
    assert np.diff(times).max() < 1.0
    assert times[-1] > script.duration_s - 0.2


@pytest.mark.parametrize("seed", (1, 11))
def test_a_random_flight_takes_off_flies_every_segment_and_lands(seed):
    script = random_script(np.random.default_rng(seed))
    sim = simulate(script.commands(), script.duration_s, seed=seed, truth=True)
    truth = sim.truth
    tilt_deg = np.degrees(np.maximum(np.abs(truth["phi"]), np.abs(truth["theta"])))
    assert tilt_deg.max() < 30.0
    for seg in script.segments:
        mid = np.searchsorted(sim.t_s, 0.5 * (seg.start_s + seg.end_s))
        if seg.kind == "ground":
            continue
        assert truth["h"][mid] > 0.15, f"not airborne in {seg}"
    # Landed and stopped at the end, on the floor after every landing.
    assert truth["h"][-1] < 0.1
    assert np.all(sim.servo_us[-1] == 0)
    for t_up in script.take_offs_s[1:]:
        k = np.searchsorted(sim.t_s, t_up - 1.0)
        assert truth["h"][k] < 0.1
