"""Import time and peak memory of the hardware-log importers (targets: any shared log in at
most 5 s; a 100 MB log without gigabytes of memory).

Each import runs in a child process, so its peak resident memory is its own: the figure
given is the child's peak after the import minus its peak with the modules loaded. The
100 MB logs are made up here (a DataFlash text log without per-message time, a DataFlash
binary log, a 102-column bracket table) and deleted afterwards.

    .venv/bin/python benchmarks/bench_import.py [--no-big] [--shared DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 5.0
BIG_MB = 100
SHARED_LOGS = (
    "px4/esc_status_log.ulg",
    "ardupilot/robert_lefebvre_octo_PM.log",
    "acsl/log_20240621_103807.log.gz",
    "acsl/log_20240613_115633.log.gz",
)


def _child(path: str) -> None:
    from quadgs.importers.detect import import_log

    before_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    wall, cpu = time.perf_counter(), time.process_time()
    table = import_log(path)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    after_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    samples = sum(len(s) for s in table.series.values())
    print(
        json.dumps(
            {
                "wall_s": wall,
                "cpu_s": cpu,
                "peak_mb": (after_kb - before_kb) / 1024,
                "samples": samples,
                "kind": table.kind,
            }
        )
    )


def _measure(path: Path) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", str(path)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _big_text(path: Path) -> None:
    from tqdm import tqdm

    head = (
        "FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format\n"
        "FMT, 130, 35, GPS, BIBcLLeeEe, Status,Time,NSats,HDop,Lat,Lng,RelAlt,Alt,Spd,GCrs\n"
        "FMT, 4, 25, CTUN, hcefhhhhh, ThrIn,SonAlt,BarAlt,WPAlt,NavThr,AngBst,CRate,ThrOut,DCRate\n"
        "FMT, 1, 17, ATT, cccccCC, RollIn,Roll,PitchIn,Pitch,YawIn,Yaw,NavYaw\n"
    )
    with open(path, "w") as f, tqdm(total=BIG_MB, unit="MB", desc="text log") as bar:
        f.write(head)
        k = 0
        while f.tell() < BIG_MB * 1e6:
            f.write(f"CTUN, 300, 0.00, {k % 2000 / 100:.2f}, 0.0, 0, 0, 12, 280, 0\n")
            f.write("ATT, 0.00, 1.25, 0.00, -2.50, 0.00, 110.50, 110.50\n")
            if k % 2 == 0:
                f.write(f"GPS, 3, {500_000_000 + 100 * k}, 8, 1.2, 44.0, -77.0, 5.0, 90.0, 0, 0\n")
            k += 1
            if k % 100_000 == 0:
                bar.n = int(f.tell() / 1e6)
                bar.refresh()


def _big_bin(path: Path) -> None:
    from tqdm import tqdm

    from quadgs.importers.dataflash_encode import MessageFormat, encode_fmt, encode_message

    ctun = MessageFormat(65, "CTUN", "Qfff", ("TimeUS", "ThI", "ThO", "BAlt"))
    att = MessageFormat(67, "ATT", "Qcccc", ("TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch"))
    with open(path, "wb") as f, tqdm(total=BIG_MB, unit="MB", desc="binary log") as bar:
        f.write(encode_fmt(ctun) + encode_fmt(att))
        k = 0
        while f.tell() < BIG_MB * 1e6:
            block = []
            for i in range(k, k + 10000):
                block.append(encode_message(ctun, [i * 2500, 0.5, 0.45, 1.0]))
                block.append(encode_message(att, [i * 2500, 1.0, 1.1, -2.0, -2.1]))
            f.write(b"".join(block))
            k += 10000
            bar.n = int(f.tell() / 1e6)
            bar.refresh()


def _big_bracket(path: Path) -> None:
    from tqdm import tqdm

    names = [
        "Current time [s]",
        "Position x [m]",
        "Position y [m]",
        "Position z [m]",
        "U control input U1 [N]",
    ] + [f"Extra {i} [-]" for i in range(97)]
    with open(path, "w") as f, tqdm(total=BIG_MB, unit="MB", desc="bracket log") as bar:
        f.write("[t] [0x1] [LogDataTag] [0x9] [1] " + ", ".join(names) + ", \n")
        k = 0
        row = ", ".join(["0.123456"] * 97)
        while f.tell() < BIG_MB * 1e6:
            f.write(f"[t] [0x2] [LogDataTag] [0x9] [{k}] {k / 100:.2f}, 0, 0, -1, 23.1, {row}, \n")
            k += 1
            if k % 20000 == 0:
                bar.n = int(f.tell() / 1e6)
                bar.refresh()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--no-big", action="store_true", help="skip the 100 MB made-up logs")
    parser.add_argument("--shared", help="the shared folder (default ../shared or $QUADGS_SHARED)")
    args = parser.parse_args(argv)
    if args.child:
        _child(args.child)
        return 0
    shared = Path(
        args.shared
        or os.environ.get("QUADGS_SHARED")
        or Path(__file__).resolve().parents[1].parent / "shared"
    )
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    ok = True
    for rel in SHARED_LOGS:
        path = shared / "reallogs" / rel
        if not path.is_file():
            print(f"{rel}: absent")
            continue
        m = _measure(path)
        ok &= m["wall_s"] <= TARGET_S
        print(
            f"{rel}: {m['kind']}, {m['samples']} samples, {m['wall_s']:.2f} s wall, "
            f"{m['cpu_s']:.2f} s CPU, +{m['peak_mb']:.0f} MB peak"
        )
    if not args.no_big:
        with tempfile.TemporaryDirectory() as tmp:
            for name, make in (
                ("big.log", _big_text),
                ("big.bin", _big_bin),
                ("big_bracket.log", _big_bracket),
            ):
                path = Path(tmp) / name
                make(path)
                m = _measure(path)
                print(
                    f"{name} ({path.stat().st_size / 1e6:.0f} MB): {m['samples']} samples, "
                    f"{m['wall_s']:.1f} s wall, {m['cpu_s']:.1f} s CPU, "
                    f"+{m['peak_mb']:.0f} MB peak"
                )
                path.unlink()
    print(f"shared logs within {TARGET_S:g} s: {'yes' if ok else 'NO'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
