"""v2 armed on the floor with the stick down for 30 s: motor widths and the attitude estimate.

Flies the twin in the plant (simulator.batch) for seeds 0..N-1, with the nominal idle width and
with a variant whose idle turns three rotors (1200 us), and prints per flight the widths
written and the largest |roll| and |pitch| estimate while armed (docs/model.md quotes them).

    .venv/bin/python benchmarks/floor_idle.py [--seeds 3]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from tqdm import tqdm

from quadgs.protocol.uplink import Var, height_ref_to_value
from quadgs.simulator.batch import simulate
from quadgs.simulator.params import NOMINAL

ARM_S = 0.7
DURATION_S = 31.0


def floor_script() -> list[tuple[float, int, int]]:
    """Stick down, ARM at 0.7 s, a heartbeat every 0.2 s."""
    cmds = [(0.6, int(Var.HEIGHT), height_ref_to_value(0.0)), (ARM_S, int(Var.MOTORS), 1)]
    cmds += [(t, int(Var.HEARTBEAT), 0) for t in np.arange(ARM_S + 0.1, DURATION_S, 0.2)]
    return cmds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="flights per vehicle")
    args = parser.parse_args()
    vehicles = {
        f"idle {NOMINAL.firmware.ground_idle_us} us": NOMINAL,
        "idle 1200 us": dataclasses.replace(
            NOMINAL, firmware=dataclasses.replace(NOMINAL.firmware, ground_idle_us=1200)
        ),
    }
    runs = [(name, seed) for name in vehicles for seed in range(args.seeds)]
    rows = []
    for name, seed in tqdm(runs, desc="floor flights", unit="flight"):
        r = simulate(floor_script(), DURATION_S, "v2", seed=seed, params=vehicles[name])
        tel = r.telemetry
        armed = r.t_s > ARM_S + 0.1
        pwm = np.stack([tel[f"pwm{i}"] for i in range(1, 5)], axis=1)[armed]
        phi_deg = np.degrees(np.abs(tel["phi"][armed]).max())
        theta_deg = np.degrees(np.abs(tel["theta"][armed]).max())
        rows.append((name, seed, pwm.min(), pwm.max(), phi_deg, theta_deg))
    print(
        "| vehicle | seed | pwm min..max [us] | max abs roll est [deg] | max abs pitch est [deg] |"
    )
    print("|---|---|---|---|---|")
    for name, seed, lo, hi, phi_deg, theta_deg in rows:
        print(f"| {name} | {seed} | {lo:.0f}..{hi:.0f} | {phi_deg:.2f} | {theta_deg:.2f} |")


if __name__ == "__main__":
    main()
