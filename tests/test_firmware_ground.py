"""v2 armed on the floor with the stick down: idle motors, a still estimate, lift-off on the stick.

The twin flies in the simulator's plant (simulator.batch, the vehicle set down level at rest).
Before this state existed the LQR's height error drove the motors at 1239-1325 us on the floor
(near hover) and the estimate wandered 5.8-6.0 deg over 30 s; now the widths are the idle
1150 us (no rotor turns) and the estimate stays within 0.03 deg. With an idle at which rotors
do turn (1200 us, a vehicle variant) the still filters keep it within 1.65 deg (seeds 0-2,
benchmarks/floor_idle.py); the flight filters let it walk 5.8 deg.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadgs.protocol.uplink import Var, height_ref_to_value
from quadgs.simulator.batch import simulate
from quadgs.simulator.params import NOMINAL

FWP = NOMINAL.firmware
ARM_S = 0.7
#: The bound the docs state for the roll and pitch estimates over 30 s armed on the floor [deg].
GROUND_ATTITUDE_BOUND_DEG = 2.5
#: A vehicle whose idle turns three rotors (M4 starts at 1260 us): the motors-on vibration.
TURNING_IDLE = dataclasses.replace(NOMINAL, firmware=dataclasses.replace(FWP, ground_idle_us=1200))


def _floor_script(duration_s: float, climb_at_s: float | None = None) -> list[tuple]:
    """Stick down, ARM, heartbeats every 0.2 s; from ``climb_at_s`` h_ref = 0.5 m."""
    cmds = [(0.6, int(Var.HEIGHT), height_ref_to_value(0.0)), (ARM_S, int(Var.MOTORS), 1)]
    t = ARM_S + 0.1
    while t < duration_s:
        cmds.append((t, int(Var.HEARTBEAT), 0))
        t += 0.2
    if climb_at_s is not None:
        cmds.append((climb_at_s, int(Var.HEIGHT), height_ref_to_value(0.5)))
    return cmds


@pytest.fixture(scope="module", params=[NOMINAL, TURNING_IDLE], ids=["idle", "turning_idle"])
def floor_flight(request):
    return simulate(_floor_script(31.0), 31.0, "v2", seed=0, params=request.param, truth=True)


def _pwm(result) -> np.ndarray:
    tel = result.telemetry
    return np.stack([tel[f"pwm{i}"] for i in range(1, 5)], axis=1)


def test_the_idle_width_is_below_every_dead_zone():
    omega = [float(NOMINAL.motor.omega_ss_radps(FWP.ground_idle_us, i)) for i in range(4)]
    assert omega == [0.0] * 4  # no rotor turns: no thrust, no vibration
    assert FWP.ground_idle_us < min(NOMINAL.motor.dead_zone_us) - 20


def test_armed_on_the_floor_with_the_stick_down_the_motors_idle(floor_flight):
    r = floor_flight
    armed = r.t_s > ARM_S + 0.1
    assert np.all(r.telemetry["armed"][armed] == 1)
    np.testing.assert_array_equal(_pwm(r)[armed], r.params.firmware.ground_idle_us)
    # the feet never leave the floor: the centre of mass stays at its rest height
    assert np.abs(r.truth["h"][armed] - NOMINAL.rest_height_m).max() < 0.002


def test_the_estimate_stays_still_for_30_s_on_the_floor(floor_flight):
    r = floor_flight
    armed = r.t_s > ARM_S + 0.1
    assert r.t_s[-1] - r.t_s[armed][0] > 30.0 - 0.1
    tel = r.telemetry
    if r.params.firmware.ground_idle_us >= min(NOMINAL.motor.dead_zone_us):
        # the rotors turn (motors-on vibration figures), yet the estimate does not walk
        assert tel["ay"][armed].std() > 1.5
    worst_deg = np.degrees(max(np.abs(tel["phi"][armed]).max(), np.abs(tel["theta"][armed]).max()))
    assert worst_deg < GROUND_ATTITUDE_BOUND_DEG


def test_raising_the_stick_lifts_off_and_holds_the_height():
    climb_s = 5.0
    r = simulate(_floor_script(15.0, climb_at_s=climb_s), 15.0, "v2", seed=1, truth=True)
    before = (r.t_s > ARM_S + 0.1) & (r.t_s < climb_s)
    np.testing.assert_array_equal(_pwm(r)[before], FWP.ground_idle_us)
    after = r.t_s > climb_s + 5.0
    h = r.truth["h"][after]
    assert h.min() > 0.3 and abs(h.mean() - 0.5) < 0.1  # in flight, near h_ref
    assert np.all(r.telemetry["armed"][after] == 1)
    phi_deg = np.degrees(np.abs(r.telemetry["phi"][after]).max())
    assert phi_deg < 10.0  # the estimate came off the ground usable
