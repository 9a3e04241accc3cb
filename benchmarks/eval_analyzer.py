"""Evaluation of the recording analyzer on simulated flights with injected effects.

Four sets, chosen with ``--sets``:

``single``
    every effect id of MODEL.md at three magnitudes on several command scripts and seeds;
``none``
    no-effect flights (the false-positive rate), some set down facing away from north;
``combo``
    five two-effect combinations;
``multi``
    ``--multi N`` flights (default 40), each carrying 3 to 7 effects drawn at random (ids,
    magnitudes across the realistic ranges of :data:`MULTI_DRAWS`, motor index, heading at
    set-down), flown by a random command script of :func:`quadgs.simulator.scripts.random_script`
    (90-200 s: hovers, height steps, roll and pitch doublets, landings and take-offs), the
    seeds rotating with the flight's index.

Each recording is analyzed without reading its metadata or ``true_`` columns. The tables: per
effect and magnitude the detection rate, the rate of extra wrong effects, the parameter error
and the held-out improvement; the false-positive rate on the no-effect flights; the smallest
magnitude detected at least half the time; for the multi set, per effect id the recall, the
median parameter error and the wrong names, and per flight whether the verdict is fully right.
An effect the flight cannot reveal (:func:`hidden_reason`) counts as named only when the
result names the tie it sits in (:func:`hidden_label` in a finding's
``indistinguishable_from`` or in the result's ``ties`` of what the flight cannot measure);
such draws are scored, never dropped. A tie excuses no wrong name: a name not present is
wrong unless its own finding is tied with a hidden effect present, or it is a compass offset
that states its tie with the set-down heading and reads the start plus the drawn offset
(:func:`reads_set_down`; the flight cannot tell the two apart).

    .venv/bin/python benchmarks/eval_analyzer.py --out /tmp/eval [--sets multi --multi 6]

The flights run on a process pool over all cores; :func:`run_job` is a plain top-level
function of a picklable job (a dict), so another executor (Dask's) can run it as well.

``--sets foreign`` runs benchmarks/eval_foreign.py instead (generic 4/6/8-motor vehicles).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

#: effect id -> (parameter compared, neutral value, magnitudes as spec tails: three each,
#: five for rangefinder_bias, whose scale and offset are seen so differently).
EFFECTS: dict[str, tuple[str, float, list[str]]] = {
    "battery_sag": (
        "rate_per_s",
        0.0,
        ["rate_per_s=0.0001", "rate_per_s=0.0003", "rate_per_s=0.0006"],
    ),
    "ground_effect": ("k", 0.0, ["k=0.5", "k=1", "k=2"]),
    "motor_gain": (
        "scale",
        1.0,
        ["motor=2,scale=0.98", "motor=4,scale=0.96", "motor=1,scale=0.92"],
    ),
    "mass": ("delta_kg", 0.0, ["delta_kg=0.02", "delta_kg=0.05", "delta_kg=0.1"]),
    "latency": ("s", 0.0, ["s=0.005", "s=0.01", "s=0.02"]),
    "gyro_scale": (
        "x",
        1.0,
        ["x=1.03,y=1.03,z=1.03", "x=1.08,y=1.08,z=1.08", "x=1.15,y=1.15,z=1.15"],
    ),
    "mag_inclination": ("deg", 0.0, ["deg=20", "deg=45", "deg=65"]),
    "motor_lag": ("tau", 0.162, ["tau=0.19", "tau=0.22", "tau=0.3"]),
    "com_offset": ("x", 0.0, ["x=0.003,y=0", "x=0.01,y=0", "x=0.02,y=0"]),
    "inertia": ("ix", 0.0081, ["scale=1.05", "scale=1.1", "scale=1.2"]),
    "gyro_bias_drift": ("x", 0.0, ["x=0.05,y=0.05,z=0", "x=0.1,y=0.1,z=0", "x=0.4,y=0.4,z=0"]),
    "accel_bias": ("z", 0.0, ["x=0,y=0,z=0.1", "x=0,y=0,z=0.2", "x=0,y=0,z=0.5"]),
    "accel_specific_force": ("", 0.0, [""]),
    "compass_soft_iron": ("a", 0.0, ["a=2,c=0", "a=5,c=0", "a=10,c=0"]),
    "yaw_torque": ("k", 0.026, ["k=0.028", "k=0.032", "k=0.04"]),
    # The scale alone, then the offset alone (seen at rest, when it reads high).
    "rangefinder_bias": ("b", 0.0, ["s=1.06", "s=1.1", "s=1,b=0.01", "s=1,b=0.02", "s=1,b=0.04"]),
    "drag": ("c", 0.0, ["c=0.1", "c=0.2", "c=0.4"]),
    "blade_flapping": ("k_f", 0.0, ["k_f=5e-6", "k_f=1e-5", "k_f=2e-5"]),
    "compass_bias": ("deg", 0.0, ["deg=3", "deg=5", "deg=10"]),
}
SCRIPTS = ("mixed", "hover_low_high", "roll_doublets", "height_steps", "pitch_doublets")
#: Effects also flown from starts facing away from north (the v2 LQR turns the vehicle to its
#: estimated north at take-off, the one heading change a flight without yaw commands has),
#: and the starts [deg], cycled over their flights.
TURN_EFFECTS = ("compass_soft_iron", "compass_bias")
START_HEADINGS_DEG = (90.0, -135.0, 150.0)
#: Extra no-effect flights from starts away from north [deg] (after the north ones).
NOMINAL_START_HEADINGS_DEG = (60.0, 135.0, -90.0, -150.0)
AWAY = " (set down facing away from north)"
COMBOS = [
    ["battery_sag:rate_per_s=0.0003", "ground_effect:k=1"],
    ["motor_gain:motor=4,scale=0.96", "mass:delta_kg=0.05"],
    ["latency:s=0.02", "mag_inclination:deg=45"],
    ["gyro_scale:x=1.08,y=1.08,z=1.08", "battery_sag:rate_per_s=0.0003"],
    ["mass:delta_kg=0.05", "ground_effect:k=1"],
]


def _mag(rng, lo: float, hi: float, signed: bool = False) -> float:
    """A magnitude in [lo, hi], with a random sign if ``signed`` (4 significant digits)."""
    x = float(rng.uniform(lo, hi)) * (float(rng.choice((-1.0, 1.0))) if signed else 1.0)
    return float(f"{x:.4g}")


def _scale(rng, lo: float, hi: float) -> float:
    """A scale factor 1 +- [lo, hi]."""
    return float(f"{1.0 + _mag(rng, lo, hi, signed=True):.4g}")


#: effect id -> draw(rng) -> parameters: the realistic ranges of the effect docs (MODEL.md's
#: table and quadgs.simulator.effects), the motor index and sign drawn too.
MULTI_DRAWS = {
    "battery_sag": lambda r: {"rate_per_s": _mag(r, 1e-4, 6e-4)},
    "ground_effect": lambda r: {"k": _mag(r, 0.5, 2.0)},
    "motor_gain": lambda r: {"motor": int(r.integers(1, 5)), "scale": _mag(r, 0.90, 0.98)},
    "mass": lambda r: {"delta_kg": _mag(r, 0.02, 0.1, signed=True)},
    "latency": lambda r: {"s": _mag(r, 0.005, 0.025)},
    "gyro_scale": lambda r: dict.fromkeys(("x", "y", "z"), _scale(r, 0.03, 0.12)),
    "mag_inclination": lambda r: {"deg": _mag(r, 20.0, 65.0)},
    "motor_lag": lambda r: {"tau": _mag(r, 0.19, 0.3), "motor": int(r.choice((0, 0, 1, 2, 3, 4)))},
    "com_offset": lambda r: {"x": _mag(r, 0.003, 0.02, True), "y": _mag(r, 0.0, 0.02, True)},
    "inertia": lambda r: {"scale": _scale(r, 0.05, 0.2)},
    "gyro_bias_drift": lambda r: {
        "x": _mag(r, 0.05, 0.4, True),
        "y": _mag(r, 0.05, 0.4, True),
        "z": _mag(r, 0.0, 0.9, True),
    },
    "accel_bias": lambda r: {
        "x": _mag(r, 0.0, 0.2, True),
        "y": _mag(r, 0.0, 0.2, True),
        "z": _mag(r, 0.1, 0.5, True),
    },
    "accel_specific_force": lambda r: {},
    "compass_soft_iron": lambda r: {
        "a": _mag(r, 2.0, 10.0, True),
        "b": _mag(r, 0.0, 3.0, True),
        "c": _mag(r, 0.0, 3.0, True),
        "d": _mag(r, 0.0, 2.0, True),
    },
    "yaw_torque": lambda r: {"k": float(r.choice((_mag(r, 0.028, 0.04), _mag(r, 0.016, 0.023))))},
    "rangefinder_bias": lambda r: (
        {"s": _scale(r, 0.04, 0.1), "b": 0.0}
        if r.random() < 0.5
        else {"s": 1.0, "b": _mag(r, 0.01, 0.04)}
    ),
    "drag": lambda r: {"c": _mag(r, 0.1, 0.4)},
    "blade_flapping": lambda r: {"k_f": _mag(r, 5e-6, 2e-5)},
    "compass_bias": lambda r: {"deg": _mag(r, 3.0, 10.0, True)},
}
#: Pairs never drawn together: drag carries the specific-force accelerometer with it.
EXCLUSIVE = ({"drag", "accel_specific_force"},)
#: Share of multi flights set down facing north (the rest: a heading drawn uniformly).
NORTH_SHARE = 0.4
#: effect id -> the parameters whose error is scored, and their neutral values.
COMPARED: dict[str, dict[str, float]] = {
    "battery_sag": {"rate_per_s": 0.0},
    "ground_effect": {"k": 0.0},
    "motor_gain": {"scale": 1.0},
    "mass": {"delta_kg": 0.0},
    "latency": {"s": 0.0},
    "gyro_scale": {"x": 1.0, "y": 1.0, "z": 1.0},
    "mag_inclination": {"deg": 0.0},
    "motor_lag": {"tau": 0.162},
    "com_offset": {"x": 0.0, "y": 0.0},
    "inertia": {"ix": 0.0081, "iy": 0.0081, "iz": 0.0162},
    "gyro_bias_drift": {"x": 0.0, "y": 0.0, "z": 0.0},
    "accel_bias": {"x": 0.0, "y": 0.0, "z": 0.0},
    "compass_soft_iron": {"a": 0.0, "b": 0.0, "c": 0.0, "d": 0.0},
    "yaw_torque": {"k": 0.026},
    "rangefinder_bias": {"s": 1.0, "b": 0.0},
    "drag": {"c": 0.0},
    "blade_flapping": {"k_f": 0.0},
    "compass_bias": {"deg": 0.0},
}


def draw_effects(rng) -> list[str]:
    """3 to 7 distinct effects with drawn parameters, as simulator specs."""
    from quadgs.effects import EFFECT_IDS, make_effect

    ids = [e for e in EFFECT_IDS if e in MULTI_DRAWS]
    count = int(rng.integers(3, 8))
    chosen: list[str] = []
    for e in rng.permutation(ids):
        if len(chosen) == count:
            break
        if any(e in pair and pair & set(chosen) for pair in EXCLUSIVE):
            continue
        chosen.append(str(e))
    return [make_effect(e, **MULTI_DRAWS[e](rng)).spec() for e in chosen]


#: Noise seed of the multi set's first flight: the README's evaluation uses this one.
MULTI_SEED = 300


def multi_plan(n: int, seed: int = MULTI_SEED) -> list[dict[str, object]]:
    """The multi-effect set: ``n`` flights, seeds rotating with the index.

    ``seed`` is the first flight's noise seed; another start (``--multi-seed 500``) shifts
    the flight index, so script, draw, heading and noise all differ from the standard set:
    the set to develop on, keeping the standard one for confirming.
    """
    import numpy as np

    jobs: list[dict[str, object]] = []
    for k in range(seed - MULTI_SEED, seed - MULTI_SEED + n):
        rng = np.random.default_rng(9000 + k)
        heading = 0.0 if rng.random() < NORTH_SHARE else float(round(rng.uniform(-180, 180)))
        jobs.append(
            {
                "kind": "multi",
                "script": f"random{k}",
                "script_seed": 19000 + k,
                "draw_seed": 29000 + k,
                "seed": MULTI_SEED + k,
                "effects": [],
                "heading_deg": heading,
                "index": k,
            }
        )
    return jobs


#: A multi flight is flown only if the vehicle stays upright (tilt below this [deg]) and is
#: off the floor in the middle of every flight segment: some draws (a long latency with a
#: slow motor and a weak yaw torque, say) leave the LQR no margin and the vehicle flips,
#: which no pilot would record. Such draws are redrawn and counted (``redraws``).
MAX_TILT_DEG = 40.0
MAX_REDRAWS = 30


def flyable_effects(job: dict[str, object], script, heading_deg: float) -> tuple[list[str], int]:
    """The job's effects: the first draw of its seed that the vehicle can fly, and the
    number of draws rejected before it."""
    import numpy as np

    from quadgs.effects import parse_effects
    from quadgs.simulator.batch import simulate

    mids = [0.5 * (s.start_s + s.end_s) for s in script.segments if s.kind != "ground"]
    for attempt in range(MAX_REDRAWS):
        effects = draw_effects(np.random.default_rng([int(job["draw_seed"]), attempt]))  # type: ignore[call-overload]
        sim = simulate(
            script.commands(),
            script.duration_s,
            seed=int(job["seed"]),  # type: ignore[call-overload]
            effects=parse_effects(effects),
            heading_deg=heading_deg,
            truth=True,
        )
        tilt = np.degrees(np.maximum(np.abs(sim.truth["phi"]), np.abs(sim.truth["theta"])))
        height = np.interp(mids, sim.t_s, sim.truth["h"])
        if tilt.max() < MAX_TILT_DEG and np.all(height > 0.15):
            return effects, attempt
    raise RuntimeError(f"no flyable draw in {MAX_REDRAWS} for flight {job['index']}")


def hidden_reason(
    effect_id: str,
    params: dict[str, float],
    heading_deg: float,
    range_scale_se: float = float("inf"),
    present: dict[str, dict[str, float]] | None = None,
) -> str:
    """Why a flight cannot reveal this effect ('' when it can), as the effect docs state.

    The v2 flight has no yaw command: its one heading change is the take-off turn to the
    estimated north. From a start within ``SOFT_IRON_MIN_SPAN_DEG`` (30 deg) of north the
    turn is too short for a soft-iron error's harmonics, which then show only as a constant
    near north, the same as a compass bias (the analyzer reports the pair tied); away from
    north, a constant compass offset is one more unknown beside the heading the vehicle was
    set down at. An offset that reads low
    is not observable in this telemetry, and the range finder's scale only on a flight
    whose height changes read it to ``RANGE_SCALE_SE_MAX`` (``range_scale_se``, the flight's
    least-squares standard error of it; its module in ``quadgs.effects``). A gyro scale and
    an inertia give the same telemetry where the accelerometer reads specific force (no
    gravity reference for the tilt; ``present``: every effect of the flight) and the start
    is within ``TURN_MIN_SPAN_DEG`` of north (no take-off turn for the compass).
    """
    from quadgs.effects.compass_soft_iron import SOFT_IRON_MIN_SPAN_DEG
    from quadgs.effects.gyro_scale import TURN_MIN_SPAN_DEG
    from quadgs.effects.rangefinder_bias import RANGE_SCALE_SE_MAX

    north = abs(heading_deg) < 1.0
    if effect_id == "compass_soft_iron" and abs(heading_deg) < SOFT_IRON_MIN_SPAN_DEG:
        return (
            f"soft iron from a start {abs(heading_deg):.0f} deg from north without yaw "
            "(tied with compass_bias)"
        )
    others = present or {}
    specific_force = "accel_specific_force" in others or bool(
        others.get("drag", {}).get("specific_force", 0.0)
    )
    rate_scale = {"gyro_scale": "inertia", "inertia": "gyro_scale"}
    if effect_id in rate_scale and specific_force and abs(heading_deg) < TURN_MIN_SPAN_DEG:
        return (
            f"a rate scale beside a specific-force accelerometer from a start "
            f"{abs(heading_deg):.0f} deg from north (tied with {rate_scale[effect_id]})"
        )
    if effect_id == "compass_bias" and not north:
        return "a constant compass offset from a start away from north"
    if effect_id == "rangefinder_bias" and params.get("b", 0.0) <= 0.0:
        if params.get("s", 1.0) == 1.0:
            return "an offset that reads low"
        if range_scale_se > RANGE_SCALE_SE_MAX:
            return f"a range-finder scale on a flight that reads it to +-{range_scale_se:.3f}"
    return ""


def hidden_label(effect_id: str, params: dict[str, float]) -> str:
    """The candidate label a tie must carry to name a hidden effect: the range finder's
    hidden part is its scale (its offset reading low is named by nothing), every other
    effect is named by its id."""
    if effect_id == "rangefinder_bias":
        scale = params.get("s", 1.0) != 1.0
        return f"rangefinder_bias ({'scale' if scale else 'offset'})"
    return effect_id


def plan(
    quick: bool, reps: int, only: set[str] | None = None, n_nominal: int | None = None
) -> list[dict[str, object]]:
    """Every job: script, seed, effect specs, and what to score.

    ``only`` keeps the effects named (and the combinations only if ``"combo"`` is named);
    ``n_nominal`` overrides the number of no-effect flights. Seeds and scripts do not depend
    on either, so a subset reruns exactly the flights of the full set.
    """
    jobs: list[dict[str, object]] = []
    base = 10 if quick else 30
    if n_nominal is None:
        n_nominal = base
    scripts = [*SCRIPTS, "long_hover"]
    for k in range(n_nominal):
        script = scripts[k % len(scripts)] if k < 28 else "long_hover"
        jobs.append({"script": script, "seed": 100 + k, "effects": [], "kind": "none"})
    index = base
    for effect, (_, _, levels) in EFFECTS.items():
        for level, tail in enumerate(levels):
            spec = effect + (":" + tail if tail else "")
            for rep in range(reps):
                script = SCRIPTS[(level + 2 * rep + index) % len(SCRIPTS)]
                index += 1
                jobs.append(
                    {
                        "script": script,
                        "seed": 200 + index - 1,
                        "effects": [spec],
                        "kind": effect,
                        "level": level,
                    }
                )
    turn = 0
    for effect in TURN_EFFECTS:
        for level, tail in enumerate(EFFECTS[effect][2]):
            for rep in range(reps):
                jobs.append(
                    {
                        "script": SCRIPTS[(level + 2 * rep + turn) % len(SCRIPTS)],
                        "seed": 700 + turn,
                        "effects": [f"{effect}:{tail}"],
                        "kind": effect,
                        "level": level,
                        "heading_deg": START_HEADINGS_DEG[turn % len(START_HEADINGS_DEG)],
                    }
                )
                turn += 1
    if n_nominal > 0:
        for k, heading in enumerate(NOMINAL_START_HEADINGS_DEG):
            jobs.append(
                {
                    "script": SCRIPTS[k % len(SCRIPTS)],
                    "seed": 650 + k,
                    "effects": [],
                    "kind": "none",
                    "heading_deg": heading,
                }
            )
    if not quick and (only is None or "combo" in only):
        for k, combo in enumerate(COMBOS):
            jobs.append(
                {
                    "script": SCRIPTS[k % len(SCRIPTS)],
                    "seed": 500 + k,
                    "effects": combo,
                    "kind": "combo",
                }
            )
    if only is not None:
        jobs = [j for j in jobs if j["kind"] in only or j["kind"] in ("none", "combo")]
    return jobs


def run_task(task: tuple[dict[str, object], str]) -> dict[str, object]:
    """:func:`run_job` for :func:`quadgs.runner.executor.run_tasks`: one picklable argument."""
    return run_job(*task)


def run_job(job: dict[str, object], out_dir: str) -> dict[str, object]:
    """Simulate, write, analyze one flight; returns the verdict and the main finding."""
    from quadgs.analyzer.scenarios import commands_for, scenarios
    from quadgs.effects import parse_effects
    from quadgs.simulator.batch import simulate

    if "script_seed" in job:
        import numpy as np

        from quadgs.simulator.scripts import random_script

        script = random_script(np.random.default_rng(int(job["script_seed"])))  # type: ignore[arg-type]
        cmds, duration_s = script.commands(), script.duration_s
        if "draw_seed" in job:
            job = dict(job)
            job["effects"], job["redraws"] = flyable_effects(
                job,
                script,
                float(job["heading_deg"]),  # type: ignore[arg-type]
            )
    else:
        scen = scenarios()[str(job["script"])]
        cmds, duration_s = commands_for(scen.schedule, scen.duration_s), scen.duration_s
    heading = float(job.get("heading_deg", 0.0))  # type: ignore[arg-type]
    start = f"_h{heading:g}" if heading else ""
    name = f"{job['kind']}_{job.get('level', 0)}_{job['script']}_{job['seed']}{start}.csv"
    path = Path(out_dir) / name
    t0 = time.perf_counter()
    simulate(
        cmds,
        duration_s,
        seed=int(job["seed"]),
        effects=parse_effects(job["effects"]),
        heading_deg=heading,
    ).write_recording(path)
    out = dict(job)
    out["file"] = name
    out["duration_s"] = duration_s
    out["simulate_s"] = time.perf_counter() - t0
    return analyze_row(out, path)


def reanalyze_task(task: tuple[dict[str, object], str]) -> dict[str, object]:
    """A row of an earlier run analysed again from its saved recording in directory
    ``task[1]`` (the same flights for two versions of the analyzer, no simulation)."""
    row, directory = task
    return analyze_row(dict(row), Path(directory) / str(row["file"]))


def analyze_row(out: dict[str, object], path: Path) -> dict[str, object]:
    """Analyse the recording at ``path`` and put the verdict and findings into ``out``."""
    from quadgs.analyzer.core import analyze
    from quadgs.errors import QuadgsError

    t0 = time.perf_counter()
    try:
        result = analyze(path, closed_loop=False)
    except QuadgsError as error:
        # A flight the analyzer refuses (e.g. it never got airborne for 10 s): scored as
        # not detected, and listed.
        out.update(elapsed_s=time.perf_counter() - t0, verdict=[], findings=[], unexplained=0)
        out["error"] = str(error)
        return out
    elapsed = time.perf_counter() - t0
    out["elapsed_s"] = elapsed
    out["verdict"] = result.verdict
    out["findings"] = [
        {
            "effect": f.effect,
            "parameters": f.parameters,
            "uncertainty": f.uncertainty,
            "fit_before": f.fit_before.get(f.channel),
            "fit_after": f.fit_after.get(f.channel),
            "indistinguishable_from": list(f.indistinguishable_from),
        }
        for f in result.findings
    ]
    out["ties"] = [list(t["effects"]) for t in result.ties]  # type: ignore[call-overload]
    out["unexplained"] = len(result.unexplained)
    if any(str(e).startswith("rangefinder_bias") for e in out["effects"]):  # type: ignore[union-attr]
        from quadgs.analyzer.flight import load_flight
        from quadgs.analyzer.model import Basis
        from quadgs.effects.rangefinder_bias import scale_se

        out["range_scale_se"] = scale_se(Basis(load_flight(path)))
    return out


def _true_value(spec: str, name: str) -> float | None:
    _, _, tail = spec.partition(":")
    for pair in tail.split(","):
        k, _, v = pair.partition("=")
        if k == name:
            return float(v)
    return None


def _param_error(row: dict[str, object]) -> float | None:
    effect = str(row["kind"])
    name, neutral, _ = EFFECTS[effect]
    spec = str(row["effects"][0])  # type: ignore[index]
    if not name:
        return None
    true = _true_value(spec, name)
    if effect == "inertia":
        true = 0.0081 * float(_true_value(spec, "scale"))  # type: ignore[arg-type]
    if true is None:
        return None
    for f in row["findings"]:  # type: ignore[union-attr]
        if f["effect"] == effect:
            params = f["parameters"]
            est = params.get(name)
            if est is None and effect == "battery_sag":
                est = params.get("per_charge")
            if est is None:
                return None
            return abs((est - neutral) - (true - neutral)) / abs(true - neutral)
    return None


def table(rows: list[dict[str, object]]) -> str:
    """The README table (markdown)."""
    lines = []
    for label, away in (
        ("No-effect flights", False),
        ("No-effect flights facing away from north", True),
    ):
        nominal = [r for r in rows if r["kind"] == "none" and bool(_start(r)) == away]
        if away and not nominal:
            continue
        fp = sum(1 for r in nominal if r["verdict"]) / max(len(nominal), 1)
        unexpl = sum(1 for r in nominal if r["unexplained"]) / max(len(nominal), 1)
        lines.append(
            f"{label}: {len(nominal)}; false-positive rate {100 * fp:.0f} % "
            f"(unexplained-structure rate {100 * unexpl:.0f} %)."
        )
    lines.append("")
    lines.append(
        "| effect | magnitude | flights | detected | extra wrong effect | parameter error "
        "(median) | held-out RMS after/before |"
    )
    lines.append("|---|---|---|---|---|---|---|")
    smallest: dict[str, str] = {}
    groups = [
        (effect, level, tail, away)
        for effect, (_, _, levels) in EFFECTS.items()
        for level, tail in enumerate(levels)
        for away in (False, True)
    ]
    for effect, level, tail, away in groups:
        group = [
            r
            for r in rows
            if r["kind"] == effect and r.get("level") == level and bool(_start(r)) == away
        ]
        if not group:
            continue
        det = [effect in r["verdict"] for r in group]  # type: ignore[operator]
        extra = [any(v != effect for v in r["verdict"]) for r in group]  # type: ignore[union-attr]
        errs = [e for e in (_param_error(r) for r in group) if e is not None]
        ratios = []
        for r in group:
            for f in r["findings"]:  # type: ignore[union-attr]
                if f["effect"] == effect and f["fit_before"]:
                    ratios.append(f["fit_after"] / f["fit_before"])
        rate = sum(det) / len(det)
        key = effect + (AWAY if away else "")
        if rate >= 0.5 and key not in smallest:
            smallest[key] = tail or "on"
        starts = ", ".join(f"{h:g}" for h in sorted({_start(r) for r in group}))
        where = f" (starts {starts} deg)" if away else ""
        err = f"{100 * sorted(errs)[len(errs) // 2]:.0f} %" if errs else "-"
        ratio = f"{sorted(ratios)[len(ratios) // 2]:.3f}" if ratios else "-"
        lines.append(
            f"| {effect}{where} | {tail or 'on'} | {len(group)} | {100 * rate:.0f} % | "
            f"{100 * sum(extra) / len(extra):.0f} % | {err} | {ratio} |"
        )
    combos = [r for r in rows if r["kind"] == "combo"]
    if combos:
        lines.append("")
        lines.append("| two effects | verdict |")
        lines.append("|---|---|")
        for r in combos:
            lines.append(f"| {' + '.join(r['effects'])} | {', '.join(r['verdict']) or '[]'} |")  # type: ignore[arg-type]
    lines.append("")
    lines.append("Smallest magnitude detected at least half the time:")
    for effect in [*EFFECTS, *(e + AWAY for e in TURN_EFFECTS)]:
        lines.append(f"- {effect}: {smallest.get(effect, 'not detected at these magnitudes')}")
    refused = [r for r in rows if r.get("error")]
    if refused:
        lines.append("")
        lines.append("Recordings the analyzer refused (scored as not detected):")
        for r in refused:
            lines.append(f"- {r['file']} ({' + '.join(r['effects']) or 'no effect'}): {r['error']}")  # type: ignore[arg-type]
    times = sorted(float(r["elapsed_s"]) for r in rows)  # type: ignore[arg-type]
    lines.append("")
    lines.append(
        f"Analysis time per recording: median {times[len(times) // 2]:.1f} s, "
        f"max {times[-1]:.1f} s (shared 2-core machine)."
    )
    return "\n".join(lines)


def _spec_values(spec: str) -> tuple[str, dict[str, float]]:
    """The id and every parameter (defaults filled in) of a simulator spec."""
    from quadgs.effects import parse_effect

    effect = parse_effect(spec)
    values = effect.parameters
    if effect.id == "inertia":
        for axis, nominal in zip(("ix", "iy", "iz"), (0.0081, 0.0081, 0.0162), strict=True):
            values[axis] = values[axis] or nominal * values["scale"]
    return effect.id, values


def multi_error(effect_id: str, true: dict[str, float], found: dict[str, float]) -> float | None:
    """Relative parameter error: |found - true| / |true - neutral| over the scored
    parameters the finding reports and the draw moved off neutral."""
    import numpy as np

    neutral = COMPARED.get(effect_id, {})
    if effect_id == "battery_sag" and "rate_per_s" not in found and "per_charge" in found:
        # Charge drawn in hover-seconds: per hover-second, the same scale as per second.
        found = {"rate_per_s": found["per_charge"]}
    names = [k for k in neutral if k in found and abs(true[k] - neutral[k]) > 1e-12]
    if not names:
        return None
    t = np.array([true[k] for k in names])
    n = np.array([neutral[k] for k in names])
    f = np.array([found[k] for k in names])
    return float(np.linalg.norm(f - t) / np.linalg.norm(t - n))


#: A compass offset read against the set-down heading names that tie when it reads the
#: start heading plus the drawn offset within this many standard errors ...
SET_DOWN_SE = 3.0
#: ... or this many degrees [deg] (the finding's whole-degree compass and its error).
SET_DOWN_DEG = 2.0
#: The tie a compass offset found from a start away from north states (core's ties).
SET_DOWN_TIE = ["compass_bias", "the set-down heading"]


def reads_set_down(row: dict[str, object], finding: dict[str, object], offset_deg: float) -> bool:
    """True when ``finding`` is a compass offset that names its tie with the set-down heading:
    the result states that tie, and the offset reads the start heading plus
    ``offset_deg`` (the drawn compass offset, 0 when none is drawn) within
    :data:`SET_DOWN_SE` standard errors or :data:`SET_DOWN_DEG`.

    The v2 flight starts its estimate at north and turns to the compass's north at
    take-off, so a vehicle set down at ``h`` with a true compass and one set down at north
    with an offset ``h`` give the same telemetry: the offset read is the pair's sum, and
    with the tie stated it is the tie named, in either direction (a drawn offset that the
    start hides, or a start read as an offset), never a name for something else.
    """
    if finding.get("effect") != "compass_bias" or SET_DOWN_TIE not in (row.get("ties") or []):
        return False
    value = float(finding["parameters"]["deg"])  # type: ignore[index]
    se = float((finding.get("uncertainty") or {}).get("deg", 0.0))  # type: ignore[union-attr]
    se = se if math.isfinite(se) else 0.0
    error = abs((value - _start(row) - offset_deg + 180.0) % 360.0 - 180.0)
    return error <= max(SET_DOWN_SE * se, SET_DOWN_DEG)


def score_multi(row: dict[str, object]) -> dict[str, object]:
    """One multi flight scored: per effect present whether it is named (an unrevealable one
    by its tie), its parameter error, and the wrong names of the verdict."""
    present = dict(_spec_values(str(spec)) for spec in row["effects"])  # type: ignore[union-attr]
    heading = _start(row)
    se = float(row.get("range_scale_se", float("inf")))  # type: ignore[arg-type]
    hidden = {e: hidden_reason(e, p, heading, se, present) for e, p in present.items()}
    hidden = {e: why for e, why in hidden.items() if why}
    findings = row["findings"]  # type: ignore[assignment]
    verdict = list(row["verdict"])  # type: ignore[call-overload]
    # A hidden effect is named by a tie that names it: a finding's, or one of what the
    # flight could not measure (the result's ties). Neither excuses a wrong name below.
    tied = {t for f in findings for t in f.get("indistinguishable_from") or []}  # type: ignore[union-attr]
    tied |= {str(t[0]) for t in row.get("ties") or []}  # type: ignore[union-attr]
    named = {
        e: e in verdict or (e in hidden and hidden_label(e, present[e]) in tied) for e in present
    }
    offset = present.get("compass_bias", {}).get("deg", 0.0)
    set_down = any(reads_set_down(row, f, offset) for f in findings)  # type: ignore[union-attr, arg-type]
    if "compass_bias" in hidden and "compass_bias" in verdict:
        # Hidden by the start, named with a value: the value must read the pair's sum.
        named["compass_bias"] = set_down
    wrong = [
        v
        for v in verdict
        if v not in present
        and not (v == "compass_bias" and set_down)
        and not any(
            f["effect"] == v and set(f.get("indistinguishable_from") or []) & set(hidden)
            for f in findings  # type: ignore[union-attr]
        )
    ]
    errors: dict[str, float] = {}
    for f in findings:  # type: ignore[union-attr]
        e = f["effect"]
        if e in present and e not in errors:
            err = multi_error(e, present[e], f["parameters"])
            if err is not None:
                errors[e] = err
    return {
        "present": sorted(present),
        "hidden": hidden,
        "named": named,
        "wrong": wrong,
        "errors": errors,
        "full": all(named.values()) and not wrong,
    }


def multi_table(rows: list[dict[str, object]]) -> str:
    """The multi-effect set's tables (markdown): per effect id, then per flight."""
    import numpy as np

    multi = [r for r in rows if r["kind"] == "multi"]
    if not multi:
        return ""
    scores = [score_multi(r) for r in multi]
    lines = [
        "| effect (multi set) | present | named | recall | of them unrevealable | "
        "median parameter error | named wrongly |",
        "|---|---|---|---|---|---|---|",
    ]
    ids = sorted(
        {e for s in scores for e in s["present"]} | {w for s in scores for w in s["wrong"]}
    )
    total = named_total = 0
    errs_all: list[float] = []
    for e in ids:
        n_present = sum(e in s["present"] for s in scores)
        n_named = sum(bool(s["named"].get(e)) for s in scores)
        n_hidden = sum(e in s["hidden"] for s in scores)
        errs = [s["errors"][e] for s in scores if e in s["errors"] and s["named"].get(e)]
        errs_all += errs
        n_wrong = sum(e in s["wrong"] for s in scores)
        total += n_present
        named_total += n_named
        recall = f"{100 * n_named / n_present:.0f} %" if n_present else "-"
        err = f"{100 * float(np.median(errs)):.0f} %" if errs else "-"
        lines.append(
            f"| {e} | {n_present} | {n_named} | {recall} | {n_hidden} | {err} | {n_wrong} |"
        )
    full = sum(bool(s["full"]) for s in scores)
    wrong_total = sum(len(s["wrong"]) for s in scores)
    med = f"{100 * float(np.median(errs_all)):.0f} %" if errs_all else "-"
    lines += [
        "",
        f"Multi-effect set: {len(multi)} flights, {total} effects present; named "
        f"{named_total} ({100 * named_total / max(total, 1):.0f} %); flights fully right "
        f"{full} ({100 * full / len(multi):.0f} %); wrong names {wrong_total}; median "
        f"parameter error of the named {med}; draws the vehicle could not fly, redrawn: "
        f"{sum(int(r.get('redraws') or 0) for r in multi)}.",
        "",
        "| flight | length [s] | start [deg] | effects | verdict | fully right | missed | wrong |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r, s in zip(multi, scores, strict=True):
        missed = [
            e + (" (unrevealable)" if e in s["hidden"] else "")
            for e, ok in s["named"].items()
            if not ok
        ]
        lines.append(
            f"| {r['index']} | {float(r.get('duration_s') or 0):.0f} | {_start(r):g} | "
            f"{' + '.join(str(x) for x in r['effects'])} | {', '.join(r['verdict']) or '[]'} | "
            f"{'yes' if s['full'] else 'no'} | {', '.join(missed) or '-'} | "
            f"{', '.join(s['wrong']) or '-'} |"
        )
    per_s = [
        (float(r["elapsed_s"]) + float(r.get("simulate_s") or 0)) / float(r["duration_s"]) * 200
        for r in multi
        if r.get("duration_s")
    ]
    if per_s:
        lines += [
            "",
            f"Time per 200 s of flight (simulate + analyze, scaled by length): median "
            f"{float(np.median(per_s)):.0f} s, max {max(per_s):.0f} s.",
        ]
    return "\n".join(lines)


SETS = ("single", "none", "combo", "multi")


def main(argv: list[str] | None = None) -> int:
    rest = list(sys.argv[1:] if argv is None else argv)
    if "--sets" in rest and rest[rest.index("--sets") + 1 :][:1] == ["foreign"]:
        # Vehicles that are not the thesis vehicle: their own set and flags (eval_foreign.py).
        import eval_foreign

        i = rest.index("--sets")
        return eval_foreign.main(rest[:i] + rest[i + 2 :])
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="/tmp/quadgs_eval", help="directory for recordings")
    parser.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="processes (default: all cores)"
    )
    parser.add_argument(
        "--cluster", metavar="tcp://SCHEDULER", help="run the flights on a Dask cluster instead"
    )
    parser.add_argument(
        "--sets",
        default=",".join(SETS),
        help=f"comma-separated sets to fly, of {', '.join(SETS)} (default all)",
    )
    parser.add_argument("--multi", type=int, default=40, help="flights of the multi set")
    parser.add_argument(
        "--multi-seed",
        type=int,
        default=MULTI_SEED,
        help=f"noise seed of the multi set's first flight (default {MULTI_SEED}, the standard "
        "set; another start flies other scripts and draws too, for development)",
    )
    parser.add_argument("--quick", action="store_true", help="10 no-effect flights, no combos")
    parser.add_argument("--reps", type=int, default=1, help="flights per effect and magnitude")
    parser.add_argument("--table-only", action="store_true", help="reprint from results.json")
    parser.add_argument(
        "--only", help="comma-separated effect ids to evaluate (add 'combo' for the combinations)"
    )
    parser.add_argument("--nominal", type=int, help="number of no-effect flights (default 30)")
    parser.add_argument(
        "--reanalyze",
        metavar="DIR",
        help="analyse again the recordings of an earlier run's DIR/results.json (the same "
        "flights, no simulation; --sets and --only still choose among them)",
    )
    args = parser.parse_args(argv)
    sets = set(args.sets.split(","))
    if not sets <= set(SETS):
        parser.error(f"--sets: unknown sets {sorted(sets - set(SETS))}; choose from {SETS}")
    if args.multi < 0 or args.workers < 1:
        parser.error("--multi must be >= 0 and --workers >= 1")
    only = set(args.only.split(",")) if args.only else None
    if only is not None and not only <= {*EFFECTS, "combo"}:
        parser.error(f"--only: unknown ids {sorted(only - {*EFFECTS, 'combo'})}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results_path = out / "results.json"
    if args.table_only:
        rows = json.loads(results_path.read_text())
        print(_tables(rows))
        return 0
    from tqdm import tqdm

    if args.reanalyze:
        return _reanalyze(Path(args.reanalyze), out, sets, only, args)
    jobs = [
        j
        for j in plan(args.quick, args.reps, only, args.nominal)
        if {"none": "none", "combo": "combo"}.get(str(j["kind"]), "single") in sets
    ]
    if "multi" in sets:
        jobs += multi_plan(args.multi, args.multi_seed)
    # The long flights first, so that the pool does not end on one of them alone.
    jobs.sort(key=lambda j: j["kind"] != "multi")
    from quadgs.runner.executor import run_tasks

    rows: list[dict[str, object]] = []
    failed: list[str] = []
    tasks = [(job, str(out)) for job in jobs]
    bar = tqdm(total=len(tasks), desc="evaluation", unit="flight", file=sys.stderr)
    for outcome in run_tasks(run_task, tasks, cluster=args.cluster, processes=args.workers):
        bar.update()
        if outcome.ok:
            rows.append(outcome.result)
            results_path.write_text(json.dumps(rows, indent=1, default=_jsonable))
        else:
            job = outcome.task[0]
            failed.append(f"{job['kind']} seed {job['seed']} {job['effects']}: {outcome.error}")
            bar.write(f"flight {failed[-1]} (after {outcome.attempts} attempts)", file=sys.stderr)
    bar.close()
    print(_tables(rows))
    if failed:
        print(f"\n{len(failed)} flights failed and are not in the tables:\n" + "\n".join(failed))
    return 0


def _set_of(row: dict[str, object]) -> str:
    return {"none": "none", "combo": "combo", "multi": "multi"}.get(str(row["kind"]), "single")


def _reanalyze(
    source: Path, out: Path, sets: set[str], only: set[str] | None, args: argparse.Namespace
) -> int:
    """Analyse an earlier run's recordings again (:func:`reanalyze_task`); same tables."""
    from tqdm import tqdm

    from quadgs.runner.executor import run_tasks

    try:
        earlier = json.loads((source / "results.json").read_text())
    except (OSError, ValueError) as error:
        print(f"{source / 'results.json'}: cannot read the earlier run ({error})", file=sys.stderr)
        return 2
    chosen = [
        r
        for r in earlier
        if _set_of(r) in sets and (only is None or _set_of(r) == "multi" or r["kind"] in only)
    ]
    rows: list[dict[str, object]] = []
    bar = tqdm(total=len(chosen), desc="reanalysis", unit="flight", file=sys.stderr)
    tasks = [(r, str(source)) for r in chosen]
    for outcome in run_tasks(reanalyze_task, tasks, cluster=args.cluster, processes=args.workers):
        bar.update()
        if outcome.ok:
            rows.append(outcome.result)
            (out / "results.json").write_text(json.dumps(rows, indent=1, default=_jsonable))
        else:
            bar.write(f"flight {outcome.task[0]['file']}: {outcome.error}", file=sys.stderr)
    bar.close()
    # The earlier run's order, so that two reanalyses' flight tables line up.
    order = {str(r["file"]): i for i, r in enumerate(earlier)}
    rows.sort(key=lambda r: order[str(r["file"])])
    print(_tables(rows))
    return 0


def _tables(rows: list[dict[str, object]]) -> str:
    others = [r for r in rows if r["kind"] != "multi"]
    parts = [table(others)] if others else []
    if any(r["kind"] == "multi" for r in rows):
        parts.append(multi_table(rows))
    return "\n\n".join(parts)


def _start(row: dict[str, object]) -> float:
    """The start heading [deg] a row's flight was set down at (0: north)."""
    return float(row.get("heading_deg") or 0.0)  # type: ignore[arg-type]


def _jsonable(x: object) -> object:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return str(x)


if __name__ == "__main__":
    sys.exit(main())
