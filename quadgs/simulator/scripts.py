"""Random command scripts: v2 flights a pilot might fly, drawn from a seeded generator.

A script is a sequence of :class:`Segment` s between power-on and the end of the flight:
on the floor (stick down; a landing when it follows a flight segment), hovers, height steps
and roll or pitch doublets at a height. :func:`random_script` draws one from a
``numpy.random.Generator``; :meth:`Script.commands` turns it into the station's packets as
PROTOCOL.md's v2 station sends them: ARM with the stick down
before every take-off (the landing cut stops the motors at touch-down and only an ARM
restarts them), then roll, pitch, height and a heartbeat at 20 Hz for the whole flight, so
the heartbeat failsafe never fires.

Nothing here does I/O; the same generator state gives the same script.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadgs.protocol.uplink import (
    MOTORS_ARM,
    Var,
    height_ref_to_value,
    pitch_ref_to_value,
    roll_ref_to_value,
)
from quadgs.simulator.commands import Command

#: The station's setpoint stream period [s] (20 Hz).
SEND_PERIOD_S = 0.05
#: The v2 firmware boots in about 0.5 s; the first ARM goes out after it [s since power-on].
FIRST_ARM_S = 1.0
#: Heights a flight segment may command [m]: above the landing cut's arming height (0.20 m)
#: with a margin, below the 1 m top of the v2 height stick.
HEIGHT_RANGE_M = (0.25, 0.8)
#: Roll and pitch doublet amplitudes [deg] (the v2 stick reaches 10 deg).
DOUBLET_DEG = (3.0, 9.0)
#: Time on the floor for a landing and the next take-off [s]: the descent from 0.8 m takes
#: about 3 s, the rest is a stop long enough to show the floor reading.
GROUND_S = (6.0, 12.0)
#: The last landing starts this long before the end [s] (touch-down and rest on the floor).
FINAL_GROUND_S = (8.0, 12.0)
KINDS = ("ground", "hover", "steps", "roll_doublets", "pitch_doublets")


@dataclass(frozen=True)
class Segment:
    """One part of a flight.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    start_s, end_s : float
        When it begins and ends [s since power-on].
    heights_m : tuple of float
        The height setpoints [m], held for equal shares of the segment (one for a hover or
        doublets; none on the floor).
    amplitude_rad : float
        Doublet amplitude [rad] (+a for a period, -a for a period, then level for two).
    period_s : float
        Doublet half-length [s].
    """

    kind: str
    start_s: float
    end_s: float
    heights_m: tuple[float, ...] = ()
    amplitude_rad: float = 0.0
    period_s: float = 0.0

    def setpoints(self, t_s: float) -> tuple[float, float, float]:
        """``(roll_ref [rad], pitch_ref [rad], height_ref [m])`` at ``t_s`` within it."""
        if self.kind == "ground":
            return 0.0, 0.0, 0.0
        local = t_s - self.start_s
        share = (self.end_s - self.start_s) / len(self.heights_m)
        height = self.heights_m[min(int(local // share), len(self.heights_m) - 1)]
        if self.kind not in ("roll_doublets", "pitch_doublets"):
            return 0.0, 0.0, height
        # Level for the first 3 s: the doublets start from a settled hover.
        phase = ((local - 3.0) % (4 * self.period_s)) / self.period_s
        angle = 0.0
        if local >= 3.0 and phase < 1:
            angle = self.amplitude_rad
        elif local >= 3.0 and phase < 2:
            angle = -self.amplitude_rad
        if self.kind == "roll_doublets":
            return angle, 0.0, height
        return 0.0, angle, height


@dataclass(frozen=True)
class Script:
    """A whole flight: its segments, back to back from power-on to ``duration_s``.

    Attributes
    ----------
    duration_s : float
        Flight length from power-on [s].
    segments : tuple of Segment
        In time order; the first and last are on the floor.
    """

    duration_s: float
    segments: tuple[Segment, ...]

    def setpoints(self, t_s: float) -> tuple[float, float, float]:
        """The setpoints at ``t_s`` [s since power-on] (stick down outside the segments)."""
        for seg in self.segments:
            if seg.start_s <= t_s < seg.end_s:
                return seg.setpoints(t_s)
        return 0.0, 0.0, 0.0

    @property
    def take_offs_s(self) -> tuple[float, ...]:
        """Start of each flight segment that follows one on the floor [s since power-on]."""
        return tuple(
            b.start_s
            for a, b in zip(self.segments, self.segments[1:], strict=False)
            if a.kind == "ground" and b.kind != "ground"
        )

    def commands(self) -> tuple[Command, ...]:
        """The station's packets: ARM before each take-off, setpoints at 20 Hz.

        The telemetry profile is left to the simulator (``simulate`` selects the full one).

        Returns
        -------
        tuple of Command
            Sorted by time.
        """
        out = []
        # Stick down, then ARM: once before each take-off (accepted only with the stick down).
        for t_up in self.take_offs_s:
            t_arm = max(FIRST_ARM_S, t_up - 0.5)
            out.append(Command(round(t_arm - 0.1, 4), int(Var.HEIGHT), height_ref_to_value(0.0)))
            out.append(Command(round(t_arm, 4), int(Var.MOTORS), MOTORS_ARM))
        n = math.floor((self.duration_s - FIRST_ARM_S) / SEND_PERIOD_S)
        for k in range(1, n):
            t = round(FIRST_ARM_S + k * SEND_PERIOD_S, 4)
            roll, pitch, height = self.setpoints(t)
            out += [
                Command(t, int(Var.ROLL), roll_ref_to_value(roll)),
                Command(t, int(Var.PITCH), pitch_ref_to_value(pitch)),
                Command(t, int(Var.HEIGHT), height_ref_to_value(height)),
                Command(t, int(Var.HEARTBEAT), k % 255),
            ]
        return tuple(sorted(out, key=lambda c: c.t_s))

    def describe(self) -> str:
        """One line per segment (for logs and reports)."""
        lines = []
        for s in self.segments:
            what = s.kind
            if s.heights_m:
                what += " at " + "/".join(f"{h:.2f}" for h in s.heights_m) + " m"
            if s.amplitude_rad:
                what += f", {math.degrees(s.amplitude_rad):.1f} deg every {s.period_s:.1f} s"
            lines.append(f"{s.start_s:6.1f}-{s.end_s:6.1f} s  {what}")
        return "\n".join(lines)


def _flight_segment(rng: np.random.Generator, start_s: float, length_s: float) -> Segment:
    kind = str(rng.choice(KINDS[1:]))
    lo, hi = HEIGHT_RANGE_M
    end_s = start_s + length_s
    if kind == "steps":
        count = int(rng.integers(3, 7))
        heights = tuple(round(float(h), 3) for h in rng.uniform(lo, hi, count))
        return Segment(kind, start_s, end_s, heights)
    # Doublets fly a little below the top so that the tilt's height loss stays in range.
    height = round(float(rng.uniform(lo + 0.05, hi - 0.1 if kind != "hover" else hi)), 3)
    if kind == "hover":
        return Segment(kind, start_s, end_s, (height,))
    amplitude = math.radians(float(rng.uniform(*DOUBLET_DEG)))
    return Segment(kind, start_s, end_s, (height,), amplitude, float(rng.uniform(0.8, 2.0)))


def random_script(
    rng: np.random.Generator,
    duration_s: float | None = None,
    duration_range_s: tuple[float, float] = (90.0, 200.0),
) -> Script:
    """Draw a flight: take-off, 3 to 9 flight segments with 0 to 2 landings and take-offs
    between them, and a final landing.

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness.
    duration_s : float, optional
        Flight length [s since power-on]; drawn from ``duration_range_s`` if not given.
    duration_range_s : (float, float)
        Range of the drawn length [s].

    Returns
    -------
    Script
    """
    if duration_s is None:
        duration_s = float(rng.uniform(*duration_range_s))
    duration_s = round(float(duration_s), 1)
    if duration_s < 40.0:
        raise ValueError(f"random_script: a flight of {duration_s} s is too short (>= 40 s)")
    take_off_s = round(float(rng.uniform(2.0, 3.5)), 2)
    land_s = round(duration_s - float(rng.uniform(*FINAL_GROUND_S)), 2)
    airborne_s = land_s - take_off_s
    landings = int(rng.integers(0, 3 if airborne_s > 120 else 2))
    grounds = [round(float(rng.uniform(*GROUND_S)), 2) for _ in range(landings)]
    flying_s = airborne_s - sum(grounds)
    # Segments of 10..35 s; the pieces between landings hold at least one each.
    count = max(landings + 1, min(9, int(flying_s // 20.0)))
    shares = rng.dirichlet(np.full(count, 4.0)) * flying_s
    landing_after = set(
        rng.choice(np.arange(count - 1), size=landings, replace=False).tolist() if landings else []
    )
    segments = [Segment("ground", 0.0, take_off_s)]
    t = take_off_s
    for k, share in enumerate(shares):
        end = land_s if k == count - 1 else round(t + float(share), 2)
        segments.append(_flight_segment(rng, t, end - t))
        t = end
        if k in landing_after:
            g = grounds.pop()
            segments.append(Segment("ground", t, round(t + g, 2)))
            t = round(t + g, 2)
    segments.append(Segment("ground", land_s, duration_s))
    return Script(duration_s, tuple(segments))
