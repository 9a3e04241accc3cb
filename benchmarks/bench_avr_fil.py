"""Real-time factor of the firmware-in-the-loop vehicle (the compiled sketch in simavr).

Flies a take-off / hover / landing script for ``--seconds`` of simulated time three ways,
in the same run:

- ``AvrVehicle``: simavr running the ATmega1280 build, lockstepped with the plant every 1 ms;
- the emulator alone: the same ELF in the harness, run in 20 ms slices with nothing else
  (what simavr itself costs, without the plant and sensor kernels or ctypes);
- ``SimulatedVehicle("v2")``: the Python twin, the baseline.

Prints simulated seconds per wall-clock second (real-time factor, > 1 is faster than the
real board) and the twin's speed over the emulator's. ``--plot PNG`` also draws both
flights (height, roll, pitch, ESC 1 widths).

Usage: ``.venv/bin/python benchmarks/bench_avr_fil.py [--seconds 10] [--plot fil.png]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from quadgs.protocol.uplink import Var, encode
from quadgs.simulator.avr import AvrBoard, AvrVehicle
from quadgs.simulator.params import NOMINAL
from quadgs.simulator.vehicle import SimulatedVehicle

TICK_S = NOMINAL.firmware.period_s
STICK_DOWN, CENTRE = 254, 127


def script(tick: int, seconds: float) -> bytes:
    """Full telemetry, ARM at 0.8 s, climb to 0.5 m at 1 s, stick down for the last 2.5 s."""
    t = tick * TICK_S
    out = b""
    if tick == 1:
        out += encode(Var.PROFILE, 1)
    if tick == round(0.8 / TICK_S):
        out += encode(Var.HEIGHT, STICK_DOWN) + encode(Var.MOTORS, 1)
    if t >= 1.0 and tick % 2 == 0:
        height = CENTRE if t < seconds - 2.5 else STICK_DOWN
        out += encode(Var.ROLL, CENTRE) + encode(Var.PITCH, CENTRE) + encode(Var.HEIGHT, height)
        out += encode(Var.HEARTBEAT, (tick // 2) % 250)
    return out


def fly(vehicle, seconds: float, label: str) -> tuple[float, list[dict[str, float]]]:
    """Fly the script; return the wall time [s] and the truth records."""
    ticks = round(seconds / TICK_S)
    truth = []
    start = time.perf_counter()
    for tick in tqdm(range(ticks), desc=label, unit="tick", leave=False):
        vehicle.receive(script(tick, seconds))
        truth.append(vehicle.step()[1])
    return time.perf_counter() - start, truth


def emulator_alone(seconds: float, mcu: str) -> float:
    """Wall time [s] of ``seconds`` of the bare emulator (sensors constant, no plant)."""
    # At rest: accelerometer at 0 g on x, y and 1 g on z, gyros at rest, range finder close.
    rest = np.array([512, 512, 614, 381, 381, 381, 1023])
    with AvrBoard(mcu) as board:
        board.set_inputs(rest, 0)
        start = time.perf_counter()
        for tick in range(round(seconds / TICK_S)):
            data = script(tick, seconds)
            if data:
                board.send(data)
            board.run_us(round(TICK_S * 1e6))
            board.read_downlink()
        return time.perf_counter() - start


def plot(path: Path, avr_truth, twin_truth, pulses) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    for truth, label in ((twin_truth, "Python twin (v2)"), (avr_truth, "sketch in simavr")):
        t = np.array([r["t"] for r in truth])
        axes[0].plot(t, [r["h"] for r in truth], label=label)
        axes[1].plot(t, np.degrees([r["phi"] for r in truth]), label=label)
        axes[2].plot(t, np.degrees([r["theta"] for r in truth]), label=label)
    rise = [p[0] for p in pulses[0]]
    axes[3].step(rise, [p[1] for p in pulses[0]], where="post", label="ESC 1, measured on pin 6")
    axes[0].set_ylabel("height h [m]")
    axes[1].set_ylabel("roll [deg]")
    axes[2].set_ylabel("pitch [deg]")
    axes[3].set_ylabel("pulse [us]")
    axes[3].set_xlabel("time since power-on [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle("Firmware in the loop: the same script through the twin and the compiled sketch")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated flight [s]")
    parser.add_argument("--mcu", default="atmega1280", choices=("atmega1280", "atmega2560"))
    parser.add_argument("--plot", type=Path, help="write the two flights to this PNG")
    args = parser.parse_args()
    if args.seconds < 4.0:
        parser.error("--seconds must be at least 4 (boot, climb, landing)")

    with AvrVehicle(mcu=args.mcu, seed=0, record_pulses=True) as avr:
        avr_wall, avr_truth = fly(avr, args.seconds, "simavr")
        pulses = avr.pulses
        load = avr.board.cpu_load()
    alone_wall = emulator_alone(args.seconds, args.mcu)
    twin_wall, twin_truth = fly(SimulatedVehicle("v2", seed=0), args.seconds, "twin")

    s = args.seconds
    print(f"simulated flight: {s:.1f} s, {args.mcu}")
    rows = (
        ("AvrVehicle (simavr + plant)", avr_wall),
        ("emulator alone", alone_wall),
        ("SimulatedVehicle (Python twin)", twin_wall),
    )
    for label, wall in rows:
        print(f"{label:32s} {wall:6.2f} s wall, real-time factor {s / wall:6.2f}")
    print(f"sketch CPU load (cycles awake / all, boot included): {load:.1%}")
    print(f"twin / FIL speed: {avr_wall / twin_wall:.0f}x")
    # The two flights draw different noise: compare them as two flights, by their statistics.
    lo, hi = 3.0, args.seconds - 2.5
    for label, truth in (("sketch in simavr", avr_truth), ("Python twin", twin_truth)):
        hover = [r for r in truth if lo <= r["t"] < hi]
        h = np.array([r["h"] for r in hover])
        roll = np.degrees([r["phi"] for r in hover])
        pitch = np.degrees([r["theta"] for r in hover])
        print(
            f"hover {lo:.0f}-{hi:.1f} s, {label:17s}: h {h.mean():.3f} +- {h.std():.3f} m, "
            f"roll sd {roll.std():.2f} deg, pitch sd {pitch.std():.2f} deg"
        )
    if args.plot:
        plot(args.plot, avr_truth, twin_truth, pulses)
        print(f"plot: {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
