"""Batch speed: a 120 s flight at full fidelity, against anchors measured in the same run.

- ``simulate``: a v2 flight (boot, take-off, hover with 20 Hz heartbeats) of 120 s from
  power-on: 1 kHz RK4 physics, 50 Hz firmware twin, ADC-level sensors with noise. CPU time
  of one core (``time.process_time``) and wall time, best and median of several runs.
- the plant alone in the compiled loop, and the same model's RK4 in plain Python (the very
  same functions run uncompiled through numba's ``py_func``: one source of the equations),
  over 2 s of flight, scaled to 120 s.
- ``simulate_many``: N parameter variants (mass, motor gain, ground effect) in one call,
  per variant against a single flight, on one and on two threads.
- RotorPy (PyPI ``rotorpy``), if installed: its Hummingbird hovering under its SE(3)
  controller for 10 s at its default 500 Hz, scaled to 120 s.

Run: ``.venv/bin/python benchmarks/bench_sim_batch.py [--runs N] [--variants N] [--json F]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
from numba import njit

from quadgs.effects import parse_effects
from quadgs.simulator import plant
from quadgs.simulator.batch import Variant, simulate, simulate_many
from quadgs.simulator.commands import Command
from quadgs.simulator.params import NOMINAL

FLIGHT_S = 120.0


def _commands() -> list[Command]:
    cmds = [Command(0.9, 3, 254), Command(1.0, 4, 1), Command(1.5, 3, 127)]
    cmds += [Command(0.6 + 0.05 * k, 5, k % 255) for k in range(int((FLIGHT_S - 0.6) / 0.05))]
    return cmds


def _timed(fn, runs: int) -> dict[str, float]:
    cpu, wall = [], []
    for _ in range(runs):
        c0, w0 = time.process_time(), time.perf_counter()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return {
        "cpu_best_s": min(cpu),
        "cpu_median_s": statistics.median(cpu),
        "wall_best_s": min(wall),
        "wall_median_s": statistics.median(wall),
    }


def _plant_python(seconds: float) -> float:
    # The compiled kernels' own Python source, run by the interpreter.
    model = plant.nominal_model()
    x = plant.rest_state()
    x[plant.X_POS + 2] = -0.5
    x[plant.X_ROTOR : plant.X_ROTOR + 4] = NOMINAL.hover_omega_radps
    target = np.full(4, NOMINAL.hover_omega_radps)
    work = np.zeros((5, plant.STATE_SIZE))
    deriv = plant.derivative.py_func
    n = round(seconds / plant.PHYSICS_DT_S)
    dt = plant.PHYSICS_DT_S
    c0 = time.process_time()
    for k in range(n):
        k1, k2, k3, k4, xt = work
        deriv(x, k * dt, target, model, True, k1)
        xt[:] = x + 0.5 * dt * k1
        deriv(xt, k * dt + 0.5 * dt, target, model, True, k2)
        xt[:] = x + 0.5 * dt * k2
        deriv(xt, k * dt + 0.5 * dt, target, model, True, k3)
        xt[:] = x + dt * k3
        deriv(xt, k * dt + dt, target, model, True, k4)
        x += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return time.process_time() - c0


@njit(cache=True)
def _rk4_loop(x, target, model, n, dt):
    work = np.zeros((5, x.shape[0]))
    for k in range(n):
        plant.rk4_step(x, k * dt, dt, target, model, True, work)


def _plant_compiled(seconds: float) -> float:
    # The same steps as _plant_python, in one compiled loop.
    model = plant.nominal_model()
    x = plant.rest_state()
    x[plant.X_POS + 2] = -0.5
    x[plant.X_ROTOR : plant.X_ROTOR + 4] = NOMINAL.hover_omega_radps
    target = np.full(4, NOMINAL.hover_omega_radps)
    _rk4_loop(x.copy(), target, model, 10, plant.PHYSICS_DT_S)
    c0 = time.process_time()
    _rk4_loop(x, target, model, round(seconds / plant.PHYSICS_DT_S), plant.PHYSICS_DT_S)
    return time.process_time() - c0


def _rotorpy(seconds: float) -> dict[str, object]:
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.environments import Environment
        from rotorpy.trajectories.hover_traj import HoverTraj
        from rotorpy.vehicles.hummingbird_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
        from rotorpy.wind.default_winds import NoWind
    except ImportError as error:
        return {"available": False, "reason": f"not importable: {error}"}
    x0 = {
        "x": np.zeros(3),
        "v": np.zeros(3),
        "q": np.array([0.0, 0.0, 0.0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, 1788.53),
    }
    env = Environment(
        vehicle=Multirotor(quad_params, initial_state=x0),
        controller=SE3Control(quad_params),
        trajectory=HoverTraj(),
        wind_profile=NoWind(),
        sim_rate=500,
    )
    c0 = time.process_time()
    result = env.run(t_final=seconds, use_mocap=False, terminate=False, plot=False)
    cpu = time.process_time() - c0
    z = np.asarray(result["state"]["x"])[:, 2]
    return {"available": True, "cpu_s": cpu, "sim_s": seconds, "final_height_error_m": float(z[-1])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--variants", type=int, default=16)
    parser.add_argument("--json", default=None, help="write the figures here")
    parser.add_argument("--no-rotorpy", action="store_true")
    parser.add_argument("--plot", default=None, metavar="DIR", help="write a bar chart PNG")
    args = parser.parse_args()

    cmds = _commands()
    simulate(cmds, 2.0)  # load the compiled kernels (numba cache) outside the timing
    flight = _timed(lambda: simulate(cmds, FLIGHT_S), args.runs)
    check = simulate(cmds, FLIGHT_S, truth=True)
    hover_h = float(check.truth["h"][check.t_s > 10.0].mean())

    py_s = 2.0
    py_cpu = _plant_python(py_s) * FLIGHT_S / py_s
    compiled_cpu = min(_plant_compiled(FLIGHT_S) for _ in range(3))

    effects = [(f"mass:delta_kg={0.005 * k}",) for k in range(args.variants)]
    variants = [Variant(effects=parse_effects(e)) for e in effects]
    many1 = _timed(lambda: simulate_many(cmds, FLIGHT_S, variants), 2)
    many2 = _timed(lambda: simulate_many(cmds, FLIGHT_S, variants, workers=2), 2)

    rotor = {"available": False, "reason": "skipped"} if args.no_rotorpy else _rotorpy(10.0)

    steps = FLIGHT_S / plant.PHYSICS_DT_S
    report = {
        "flight_s": FLIGHT_S,
        "simulate": flight,
        "simulate_real_time_factor": FLIGHT_S / flight["cpu_best_s"],
        "simulate_us_per_physics_step": flight["cpu_best_s"] / steps * 1e6,
        "hover_height_m": hover_h,
        "plant_compiled_cpu_s": compiled_cpu,
        "plant_python_cpu_s_scaled": py_cpu,
        "python_over_compiled": py_cpu / compiled_cpu,
        "variants": args.variants,
        "simulate_many_1_thread": many1,
        "simulate_many_2_threads": many2,
        "per_variant_over_single": many1["cpu_best_s"] / args.variants / flight["cpu_best_s"],
        "rotorpy": rotor,
    }
    if rotor.get("available"):
        rotor_120 = rotor["cpu_s"] * FLIGHT_S / rotor["sim_s"]
        report["rotorpy"]["cpu_s_scaled_to_120_s"] = rotor_120
        report["rotorpy_over_simulate"] = rotor_120 / flight["cpu_best_s"]

    print(
        f"120 s v2 flight, full fidelity: {flight['cpu_best_s'] * 1e3:.1f} ms CPU best, "
        f"{flight['cpu_median_s'] * 1e3:.1f} ms median ({report['simulate_real_time_factor']:.0f}x "
        f"real time; {report['simulate_us_per_physics_step']:.2f} us per 1 ms physics step "
        f"all included; hover at {hover_h:.3f} m)"
    )
    print(
        f"plant alone, compiled: {compiled_cpu * 1e3:.1f} ms; plain Python RK4 of the same "
        f"functions: {py_cpu:.1f} s (scaled from {py_s:g} s): {report['python_over_compiled']:.0f}x"
    )
    print(
        f"{args.variants} variants: {many1['cpu_best_s'] * 1e3:.0f} ms on 1 thread "
        f"({report['per_variant_over_single']:.2f} x a single flight each), "
        f"{many2['wall_best_s'] * 1e3:.0f} ms wall on 2 threads"
    )
    if rotor.get("available"):
        print(
            f"RotorPy hover (Hummingbird, SE3, 500 Hz): {rotor['cpu_s']:.2f} s CPU for 10 s, "
            f"{report['rotorpy']['cpu_s_scaled_to_120_s']:.1f} s for 120 s: "
            f"{report['rotorpy_over_simulate']:.0f}x this simulator's full flight"
        )
    else:
        print(f"RotorPy: {rotor['reason']}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2)
    if args.plot:
        _plot(report, args.plot)


def _plot(report: dict, directory: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bars = {
        "quadgs simulate\n(full fidelity)": report["simulate"]["cpu_best_s"],
        "plant alone\n(compiled RK4)": report["plant_compiled_cpu_s"],
        "plant alone\n(plain Python RK4)": report["plant_python_cpu_s_scaled"],
    }
    if report["rotorpy"].get("available"):
        bars["RotorPy hover\n(Hummingbird, SE3)"] = report["rotorpy"]["cpu_s_scaled_to_120_s"]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.bar(list(bars), list(bars.values()), color=["C0", "C1", "C2", "C3"][: len(bars)])
    ax.set_yscale("log")
    ax.axhline(0.12, color="r", linestyle="--", label="target: 0.12 s (1000x real time)")
    ax.set_ylabel("CPU seconds for 120 s of flight")
    for i, v in enumerate(bars.values()):
        ax.text(i, v, f"{v:.3g} s", ha="center", va="bottom")
    ax.legend(loc="upper left")
    fig.tight_layout()
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "sim_batch_speed.png", dpi=120)
    print(f"wrote {out / 'sim_batch_speed.png'}")


if __name__ == "__main__":
    main()
