"""Experiments that separate two explanations a flight could not tell apart.

When the analyzer names an effect that is tied with another (an effect's
:class:`~quadgs.analyzer.effect_analysis.Tie`), it writes the experiment that would separate
them as a command script (the ``t,var,value`` CMDS.csv that ``quadgs simulate --commands`` and a
ground station can fly) and says in one sentence why that flight separates them.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from quadgs.analyzer.scenarios import Schedule, commands_for, scenarios
from quadgs.simulator.commands import Command, write_commands


@dataclass(frozen=True)
class Experiment:
    """A flight to fly next: its setpoints, its length and what it shows.

    Attributes
    ----------
    name : str
        Short id, used in the file name.
    schedule : callable
        ``t -> (roll_ref_rad, pitch_ref_rad, height_ref_m)`` since power-on.
    duration_s : float
        Length of the script [s since power-on].
    reason : str
        One sentence: why this flight separates the two explanations.
    set_down_heading_deg : float or None
        The heading [deg from north] to set the vehicle down at before power-on, when the
        experiment needs one (a command script cannot turn a v2 vehicle: it holds north).
    """

    name: str
    schedule: Schedule
    duration_s: float
    reason: str
    set_down_heading_deg: float | None = None

    def commands(self) -> list[Command]:
        """The script's packets (arm, then setpoints and heartbeats at 20 Hz)."""
        return [Command(t, v, x) for t, v, x in commands_for(self.schedule, self.duration_s)]

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write the script as CMDS.csv to ``path``; returns the path."""
        out = Path(path)
        write_commands(out, self.commands())
        notes = [f"# quadgs analyze experiment {self.name}: {self.reason}."]
        if self.set_down_heading_deg is not None:
            notes.append(
                f"# Set the vehicle down facing {self.set_down_heading_deg:g} deg from north "
                "before power-on, and analyse its recording with quadgs analyze "
                f"--set-down-heading {self.set_down_heading_deg:g}."
            )
        out.write_text("\n".join(notes) + "\n" + out.read_text())
        return out


def _flight(take_off_s: float, land_s: float, body: Callable[[float], tuple]) -> Schedule:
    def schedule(t: float) -> tuple[float, float, float]:
        if t < take_off_s or t >= land_s:
            return 0.0, 0.0, 0.0
        return body(t - take_off_s)

    return schedule


def _square(t: float, amp: float, period_s: float) -> float:
    """One doublet (+amp, -amp, rest, rest) every ``4 period_s``; nothing in the first 3 s."""
    if t < 3.0:
        return 0.0
    phase = (t % (4 * period_s)) / period_s
    return amp if phase < 1 else (-amp if phase < 2 else 0.0)


#: Doublet amplitude [deg] and half-period [s] of the attitude experiment: large enough for
#: the accelerometers to see the tilt well above their noise, slow enough for the tilt to
#: settle within each half.
DOUBLET_DEG = 8.0
DOUBLET_HALF_S = 1.5


def attitude_doublets() -> Experiment:
    """Alternating roll and pitch doublets at 0.5 m after a set-down facing east (separates
    gyro scale from inertia).

    In the rates the two are one column. A sensor that sees the true angle independently
    of the gyros tells them apart: the accelerometers see the doublets' tilt, but against
    their in-flight vibration (about 2 m/s^2 per sample) an 8 % scale error of an 8 deg
    tilt is 0.1 m/s^2, a chi-square of a few over the flight; the compass sees the
    take-off turn of a vehicle set down facing 90 deg, and the gyro-integrated yaw
    differs from it by the scale error times the turn (7 deg for 8 %), against a compass
    read to the degree.
    """
    amp = math.radians(DOUBLET_DEG)

    def body(t: float) -> tuple[float, float, float]:
        cycle = int(t // (8 * DOUBLET_HALF_S)) % 2
        value = _square(t, amp, DOUBLET_HALF_S)
        return (value, 0.0, 0.5) if cycle == 0 else (0.0, value, 0.5)

    return Experiment(
        "attitude_doublets",
        _flight(2.0, 52.0, body),
        55.0,
        f"set down facing {TURN_START_DEG:g} deg, the vehicle turns to north at take-off: the "
        "compass reads the true turn and a gyro scale error makes the gyro-integrated turn "
        "differ from it, an inertia difference does not; the roll and pitch doublets of "
        f"{DOUBLET_DEG:g} deg then give the roll and pitch rates' response to fit",
        set_down_heading_deg=TURN_START_DEG,
    )


def timing_doublets() -> Experiment:
    """Roll doublets of 8 deg at 0.5 m (separates a delay from a slow motor)."""
    scen = scenarios()["roll_doublets"]
    return Experiment(
        "timing_doublets",
        scen.schedule,
        scen.duration_s,
        "roll doublets make the controller change the widths quickly and often: a pure "
        "delay shifts the phase of every frequency alike, a slower motor also damps the "
        "fast ones",
    )


def height_steps() -> Experiment:
    """Yaw-free height steps (separates one motor's gain from a centre-of-mass offset)."""
    scen = scenarios()["height_steps"]
    return Experiment(
        "height_steps",
        scen.schedule,
        scen.duration_s,
        "height steps change the total thrust: a centre-of-mass offset's moment scales with "
        "it, a weak motor's moment with that motor's own thrust and with the yaw it causes",
    )


#: The range experiment's two heights [m], the time at each [s], the descent's ramp [s] and
#: the number of levels. Low, because the range noise grows with the square of the distance
#: (about 7 mm rms at 0.25 m, 26 mm at 0.55 m); not lower, because the v2 landing cut stops
#: the motors below 0.15 m, and a nominal vehicle stepped down from 0.5 m to 0.2 m undershot
#: to 0.20 m (a heavier one into the cut); the descent is a ramp for the same reason. Two
#: seconds is the height channel's segment, each with a free start height and rate: a step
#: inside one leaves its curvature to be read.
RANGE_STEPS_M = (0.25, 0.55)
RANGE_STEP_S = 2.0
RANGE_DESCENT_S = 1.0
RANGE_STEPS = 48


def range_steps() -> Experiment:
    """Height steps between 0.25 m and 0.55 m every 2 s (separates the range finder's scale
    from its offset).

    A scale makes each step's height change read ``s`` times what the thrust moved the
    vehicle by; an offset adds the same to every reading, which the free start height of
    each segment takes, and shows only at rest on the floor when it reads high. One flight
    reads a scale to about +-0.008 (least squares); a hover to about +-0.05.
    """
    low, high = RANGE_STEPS_M

    def body(t: float) -> tuple[float, float, float]:
        k = int(t // RANGE_STEP_S)
        if k >= RANGE_STEPS or k == 0:
            return 0.0, 0.0, low
        if k % 2:
            return 0.0, 0.0, high
        down = min((t - k * RANGE_STEP_S) / RANGE_DESCENT_S, 1.0)
        return 0.0, 0.0, high - (high - low) * down

    flying_s = RANGE_STEPS * RANGE_STEP_S + 2.0
    return Experiment(
        "range_steps",
        _flight(2.0, 2.0 + flying_s, body),
        flying_s + 5.0,
        f"height steps between {low:g} and {high:g} m every {RANGE_STEP_S:g} s: a scale "
        "error makes each step's height change read s times what the thrust moved the "
        "vehicle by, an offset leaves the changes alone and shows only at rest on the floor",
    )


#: Set-down heading [deg] of the compass experiment: a quarter turn at take-off spans enough
#: heading for the first harmonic of a soft-iron error.
TURN_START_DEG = 90.0


def take_off_turn() -> Experiment:
    """A hover after a set-down facing east (separates soft iron from a constant offset)."""
    return Experiment(
        "take_off_turn",
        _flight(2.0, 40.0, lambda t: (0.0, 0.0, 0.5)),
        43.0,
        f"set down facing {TURN_START_DEG:g} deg, the vehicle turns to north at take-off: a "
        "soft-iron error changes along the turn, a constant (hard-iron) offset does not",
        set_down_heading_deg=TURN_START_DEG,
    )


def north_set_down() -> Experiment:
    """A hover after a set-down facing north (separates a constant compass offset from the
    heading the vehicle was set down at)."""
    return Experiment(
        "north_set_down",
        _flight(2.0, 40.0, lambda t: (0.0, 0.0, 0.5)),
        43.0,
        "set down facing north (or at a heading measured on the ground and declared with "
        "--set-down-heading), the compass's reading at rest before take-off is its offset "
        "alone",
        set_down_heading_deg=0.0,
    )
