"""The station's sending timing on a real pyserial link over a pseudo-terminal.

What the station tests no longer assert (they count packets, never time them): the v2
frame rate while a pilot holds control (target 20 Hz), how soon the first KILL is on the wire
after ``kill()`` (the burst goes ahead of anything queued), how long v2's centred stream goes
on after the pilot is lost (target :data:`~quadgs.groundstation.control.CENTRE_HOLD_S`), and
the thesis firmware's packet rate (target 40 per second, one per 25 ms).

Run: ``.venv/bin/python benchmarks/bench_gs_station.py [--seconds 5] [--kills 20]``.
"""

from __future__ import annotations

import argparse
import os
import select
import tempfile
import time
import tty
from pathlib import Path

import numpy as np
from tqdm import tqdm

from quadgs.groundstation.control import CENTRE_HOLD_S
from quadgs.groundstation.station import Station, StationConfig
from quadgs.protocol.downlink import FULL_FIELDS, format_full
from quadgs.protocol.links import LinkState, open_link
from quadgs.protocol.uplink import UplinkDecoder, Var


class Pty:
    """The vehicle's end of a pseudo-terminal; the station opens ``path``."""

    def __init__(self, directory: Path) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        self.path = directory / "ttyBENCH"
        os.symlink(os.ttyname(slave), self.path)
        os.close(slave)
        self.fd = master
        self.decoder = UplinkDecoder()

    def read(self, seconds: float) -> list[tuple[float, int]]:
        """(arrival time [s], VAR) of every packet within ``seconds``."""
        out = []
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            if select.select([self.fd], [], [], left)[0]:
                now = time.monotonic()
                out += [(now, p.var) for p in self.decoder.feed(os.read(self.fd, 4096))]
        return out

    def close(self) -> None:
        os.close(self.fd)
        self.path.unlink()


def _station(pty: Pty, firmware: str) -> Station:
    station = Station(
        open_link(f"serial://{pty.path}?baud=115200"),
        StationConfig(firmware=firmware, source="serial", baud=115200),
    )
    station.start()
    if not station.link.wait_for_state(LinkState.UP, 5.0):
        raise SystemExit("the station's link did not come up")
    return station


def _armed_line() -> bytes:
    values = dict.fromkeys(FULL_FIELDS, 0.0)
    values.update(armed=1, z=0.3, z_ref=0.5, az=9.8, **{f"pwm{i}": 1250 for i in range(1, 5)})
    return format_full(values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="each rate's window [s]")
    parser.add_argument("--kills", type=int, default=20, help="KILL latency samples")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        pty = Pty(Path(tmp))
        station = _station(pty, "v2")
        station.pilot_present(True)
        pty.read(0.5)
        sent = pty.read(args.seconds)
        beats = sum(var == Var.HEARTBEAT for _, var in sent)
        print(f"v2: {beats / args.seconds:.2f} frames/s with a pilot (target 20)")
        pty.read(0.5)
        lost_s = time.monotonic()
        station.pilot_present(False)
        after = pty.read(1.0)
        last = max((t for t, _ in after), default=lost_s) - lost_s
        print(
            f"v2: centred stream for {last * 1e3:.0f} ms after the pilot left "
            f"(target {CENTRE_HOLD_S * 1e3:.0f} ms + one frame)"
        )
        station.pilot_present(True)
        os.write(pty.fd, _armed_line())
        latencies = []
        for _ in tqdm(range(args.kills), desc="KILL latency"):
            station.release_kill()
            pty.read(0.3)
            kill_s = station.kill()
            first = next((t for t, var in pty.read(0.3) if var == Var.MOTORS), None)
            if first is not None:
                latencies.append(first - kill_s)
        ms = np.array(latencies) * 1e3
        print(
            f"v2: first KILL on the wire {np.median(ms):.2f} ms median, {ms.max():.2f} ms max "
            f"({len(ms)} of {args.kills} seen)"
        )
        station.close()
        station = _station(pty, "thesis")
        station.pilot_present(True)
        pty.read(0.5)
        sent = pty.read(args.seconds)
        print(f"thesis: {len(sent) / args.seconds:.1f} packets/s (target 40)")
        station.close()
        pty.close()


if __name__ == "__main__":
    main()
