"""Cost of one firmware tick: the numba twin against the C core, in the same run.

Runs ``simulator.firmware.firmware_tick`` inside a compiled loop (as ``simulator.batch``
calls it) and the same readings through ``firmware/core/qg_core.c`` built with
``gcc -O2 -ffp-contract=off`` and driven by a C loop, so the ratio says what numba costs
over plain C on this machine. Also times one tick called from Python (the live vehicle's
path) and checks that both loops produce the same servo checksum. Times are this process's
CPU time (``time.process_time``), best of ``--repeat``, so a busy machine inflates them less.

Run: ``.venv/bin/python benchmarks/bench_firmware_tick.py [--ticks N]``.
"""

from __future__ import annotations

import argparse
import ctypes
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

from quadgs.simulator import firmware as fw

CORE = Path(__file__).resolve().parent.parent / "firmware" / "core"

_DRIVER_C = r"""
#include <stdint.h>
#include "qg_core.h"
/* n ticks over the readings adc[n][7], mag[n]; returns the sum of the servo widths. */
int64_t bench_ticks(int kind, int n, const int16_t *adc, const int16_t *mag,
                    const int16_t *cal, int n_cal)
{
    static qg_state s;
    int16_t servo[4];
    float tel[QG_FULL_FIELD_COUNT];
    int64_t sum = 0;
    int i, k;
    const uint8_t down_arm[6] = {255, 3, 254, 255, 4, 1};
    qg_init(&s, kind);
    for (i = 0; i < n_cal; i++)
        qg_calibrate_add(&s, cal + 7 * i, 0);
    qg_calibrate_finish(&s);
    qg_receive(&s, down_arm, 6);
    for (k = 0; k < n; k++) {
        qg_tick(&s, (uint32_t)(500 + 20 * k), adc + 7 * k, mag[k], servo, tel);
        for (i = 0; i < 4; i++)
            sum += servo[i];
    }
    return sum;
}
"""


@njit(cache=True)
def _numba_ticks(state, adc, mag):
    servo = np.zeros(4, dtype=np.int64)
    tel = np.zeros(fw.FULL_FIELD_COUNT)
    total = 0
    for k in range(adc.shape[0]):
        fw.firmware_tick(state, 500 + 20 * k, adc[k], mag[k], servo, tel)
        for i in range(4):
            total += servo[i]
    return total


def _readings(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    base = np.array([512, 512, 614, 381, 381, 381, 400])
    adc = base + rng.integers(-20, 21, size=(n, 7))
    mag = rng.integers(0, 3600, size=n)
    return adc.astype(np.int64), mag.astype(np.int64)


def _state(kind: str, cal: np.ndarray) -> fw.FirmwareState:
    state = fw.new_firmware_state(kind)
    fw.firmware_calibrate(state, cal, np.zeros(cal.shape[0], dtype=np.int64))
    fw.firmware_receive(state, np.array([255, 3, 254, 255, 4, 1], dtype=np.uint8))
    return state


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=1_000_000, help="ticks per measurement")
    parser.add_argument("--repeat", type=int, default=5, help="best of this many runs")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        driver = Path(tmp) / "driver.c"
        driver.write_text(_DRIVER_C)
        lib_path = Path(tmp) / "libbench.so"
        subprocess.run(
            ["gcc", "-std=c99", "-O2", "-shared", "-fPIC", "-ffp-contract=off", f"-I{CORE}",
             "-o", str(lib_path), str(driver), str(CORE / "qg_core.c"), "-lm"],
            check=True,
        )  # fmt: skip
        lib = ctypes.CDLL(str(lib_path))
        lib.bench_ticks.restype = ctypes.c_int64
        adc, mag = _readings(args.ticks, seed=1)
        cal = _readings(500, seed=2)[0]
        cal[:, 6] = 1023
        adc16 = np.ascontiguousarray(adc, dtype=np.int16)
        mag16 = np.ascontiguousarray(mag, dtype=np.int16)
        cal16 = np.ascontiguousarray(cal, dtype=np.int16)
        _numba_ticks(_state("v2", cal), adc[:10], mag[:10])  # compile outside the timing

        print(f"{'firmware':8} {'numba us/tick':>14} {'C us/tick':>10} {'ratio':>6}  checksum")
        for kind in fw.FIRMWARES:
            best_nb = best_c = float("inf")
            for _ in range(args.repeat):
                state = _state(kind, cal)
                t0 = time.process_time()
                sum_nb = _numba_ticks(state, adc, mag)
                best_nb = min(best_nb, time.process_time() - t0)
                t0 = time.process_time()
                sum_c = lib.bench_ticks(
                    fw.firmware_kind(kind),
                    args.ticks,
                    adc16.ctypes.data_as(ctypes.c_void_p),
                    mag16.ctypes.data_as(ctypes.c_void_p),
                    cal16.ctypes.data_as(ctypes.c_void_p),
                    cal16.shape[0],
                )
                best_c = min(best_c, time.process_time() - t0)
            us_nb = best_nb / args.ticks * 1e6
            us_c = best_c / args.ticks * 1e6
            same = "same" if sum_nb == sum_c else f"DIFFER {sum_nb} != {sum_c}"
            print(f"{kind:8} {us_nb:14.3f} {us_c:10.3f} {us_nb / us_c:6.2f}  {same}")

        state = _state("v2", cal)
        servo = np.zeros(4, dtype=np.int64)
        tel = np.zeros(fw.FULL_FIELD_COUNT)
        n_py = min(args.ticks, 100_000)
        t0 = time.process_time()
        for k in range(n_py):
            fw.firmware_tick(state, 500 + 20 * k, adc[k], mag[k], servo, tel)
        us_py = (time.process_time() - t0) / n_py * 1e6
        print(f"v2 tick called from Python (live vehicle path): {us_py:.2f} us")
        budget_us = 120.0 / 1000.0 / 6000 * 1e6
        print(f"budget of the whole 1 kHz tick at 1000x real time: {budget_us:.0f} us per tick")
    return 0


if __name__ == "__main__":
    sys.exit(main())
