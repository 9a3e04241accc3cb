"""Helpers shared by the simulator's tests: command scripts and a plant-only test controller."""

from __future__ import annotations

import numpy as np

from quadgs.effects import parse_effects
from quadgs.protocol.uplink import Var
from quadgs.simulator import plant
from quadgs.simulator.commands import Command
from quadgs.simulator.effects import build_model
from quadgs.simulator.scripts import Script, Segment

STICK_DOWN = 254  # VAR 3 VALUE for h_ref = 0 (D = +10)
STICK_MID = 127  # h_ref = 0.5 m
HEARTBEAT_PERIOD_S = 0.05


def heartbeats(t_start_s: float, t_end_s: float) -> list[Command]:
    """VAR 5 packets every 50 ms in [t_start_s, t_end_s)."""
    n = round((t_end_s - t_start_s) / HEARTBEAT_PERIOD_S)
    return [
        Command(t_start_s + k * HEARTBEAT_PERIOD_S, int(Var.HEARTBEAT), k % 255) for k in range(n)
    ]


def v2_takeoff(
    arm_s: float = 1.0, rise_s: float = 1.5, link_until_s: float = 60.0
) -> list[Command]:
    """Stick down, ARM, stick to mid (h_ref 0.5 m), heartbeats until ``link_until_s``."""
    return [
        Command(arm_s - 0.1, int(Var.HEIGHT), STICK_DOWN),
        Command(arm_s, int(Var.MOTORS), 1),
        Command(rise_s, int(Var.HEIGHT), STICK_MID),
        *heartbeats(0.6, link_until_s),
    ]


class PlantRig:
    """The plant alone, stepped tick by tick with servo widths chosen by the test."""

    def __init__(self, effects=(), x=None, ground: bool = True) -> None:
        self.model = build_model(parse_effects(effects))
        self.x = plant.rest_state(model=self.model) if x is None else np.array(x, dtype=float)
        self.ground = ground
        self.hist = np.zeros((plant.SERVO_HISTORY, 4), dtype=np.int64)
        self.target = np.zeros(4)
        self.work = np.zeros((5, plant.STATE_SIZE))
        self.tick = 0

    def step(self, servo_us) -> None:
        """Hold ``servo_us`` for one 20 ms tick."""
        self.hist[self.tick % plant.SERVO_HISTORY] = np.asarray(servo_us, dtype=np.int64)
        plant.plant_tick(
            self.x,
            self.tick,
            0.0,
            0.02,
            20,
            self.hist,
            self.model,
            self.ground,
            self.target,
            self.work,
        )
        self.tick += 1

    @property
    def height_m(self) -> float:
        return float(-self.x[plant.X_POS + 2])

    @property
    def euler(self) -> tuple[float, float, float]:
        return plant.euler_angles(self.x)


def hover_controller(rig: PlantRig, h_ref_m: float) -> np.ndarray:
    """A test-only PD controller on the true state (not the firmware): servo widths [us].

    Collective on height and vertical speed, differential on attitude and rate, around the
    servo bases of A.4. Enough to lift the plant, hold it and put it down.
    """
    phi, theta, psi = rig.euler
    x = rig.x
    w = x[plant.X_VEL + 2]
    p, q, r = x[plant.X_RATE : plant.X_RATE + 3]
    h = rig.height_m
    collective = 60.0 * (h_ref_m - h) + 30.0 * w
    roll = -(40.0 * phi + 8.0 * p)
    pitch = -(40.0 * theta + 8.0 * q)
    yaw = -(30.0 * psi + 10.0 * r)
    base = np.array([1254, 1250, 1265, 1322], dtype=float)
    mix = np.array(
        [
            collective + pitch + yaw,
            collective + roll - yaw,
            collective - pitch + yaw,
            collective - roll - yaw,
        ]
    )
    return np.clip(base + mix, 1000, 2000).astype(np.int64)


#: Length [s] of :func:`payload_hover`, the calibration and Analyze-tab tests' flight.
PAYLOAD_HOVER_S = 30.0


def payload_hover(t: float) -> tuple[float, float, float]:
    """``t -> (roll_ref_rad, pitch_ref_rad, height_ref_m)``: a 0.4 m hover from 2 to 28 s
    with a 0.1 rad roll and a 5 cm climb from 14 to 16 s (enough motion to separate a payload
    from its look-alikes)."""
    if t < 2.0 or t >= 28.0:
        return 0.0, 0.0, 0.0
    if 14.0 <= t < 16.0:
        return 0.1, 0.0, 0.45
    return 0.0, 0.0, 0.4


def doublet_hover(t: float) -> tuple[float, float, float]:
    """A 0.5 m hover with a roll and a pitch doublet every 8 s, landed from 36 s."""
    if t < 2.0 or t >= 36.0:
        return 0.0, 0.0, 0.0
    phase = (t - 2.0) % 8.0
    amp = np.radians(8.0)
    roll = amp if 4 <= phase < 5 else (-amp if 5 <= phase < 6 else 0.0)
    pitch = amp if 6 <= phase < 7 else (-amp if 7 <= phase < 8 else 0.0)
    return float(roll), float(pitch), 0.5


def attitude_doublets_35s(t: float) -> tuple[float, float, float]:
    """The gyro-scale/inertia experiment's doublets (8 deg, 1.5 s half period, roll then
    pitch every 12 s) at 0.5 m, cut to a 35 s flight landed from 32 s."""
    if t < 2.0 or t >= 32.0:
        return 0.0, 0.0, 0.0
    t -= 2.0
    if t < 3.0:
        return 0.0, 0.0, 0.5
    phase = (t % 6.0) / 1.5
    value = np.radians(8.0) * (1.0 if phase < 1 else (-1.0 if phase < 2 else 0.0))
    return (float(value), 0.0, 0.5) if int(t // 12.0) % 2 == 0 else (0.0, float(value), 0.5)


#: Take-off, roll then pitch doublets (5 deg, 1.2 s) at 0.45 m, landing: the height the
#: multi-effect set's random flights mostly hover at.
HOVER_DOUBLETS = Script(
    44.0,
    (
        Segment("ground", 0.0, 2.5),
        Segment("roll_doublets", 2.5, 20.0, (0.45,), float(np.radians(5.0)), 1.2),
        Segment("pitch_doublets", 20.0, 36.0, (0.45,), float(np.radians(5.0)), 1.2),
        Segment("ground", 36.0, 44.0),
    ),
)


def fly_pilot(path, pilot, duration_s: float, seed: int, effects=()):
    """Simulate the v2 vehicle flown by ``pilot`` (``t -> (roll_ref_rad, pitch_ref_rad,
    height_ref_m)``) for ``duration_s`` [s] with the effect specs ``effects``, set down facing
    north, and write the recording to ``path``; returns ``path``."""
    from quadgs.analyzer.scenarios import commands_for
    from quadgs.simulator.batch import simulate

    simulate(
        commands_for(pilot, duration_s),
        duration_s,
        seed=seed,
        effects=parse_effects(list(effects)),
    ).write_recording(path)
    return path


def fly_standard_flight(path, flight: int, effects, heading_deg: float):
    """Fly standard-set flight ``flight``'s script and noise (``--multi-seed 300``: script
    seed 19000 + flight, noise seed 300 + flight) with the effect specs ``effects``, set
    down facing ``heading_deg`` [deg]; write the recording to ``path``, return ``path``."""
    from quadgs.simulator.batch import simulate
    from quadgs.simulator.scripts import random_script

    script = random_script(np.random.default_rng(19000 + flight))
    simulate(
        script.commands(),
        script.duration_s,
        seed=300 + flight,
        effects=parse_effects(list(effects)),
        heading_deg=heading_deg,
    ).write_recording(path)
    return path
