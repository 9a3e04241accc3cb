"""Evaluation of the recording analyzer on simulated flights with injected effects.

Generates the evaluation set (every effect id of MODEL.md at three magnitudes on several
command scripts and seeds, two-effect combinations, and no-effect flights), analyzes each
recording without reading its metadata or ``true_`` columns, and prints the README table:
per effect and magnitude the detection rate, the rate of extra wrong effects, the parameter
error and the held-out improvement; the false-positive rate on the no-effect flights; the
smallest magnitude detected at least half the time.

    .venv/bin/python benchmarks/eval_analyzer.py --out /tmp/eval [--workers 2] [--quick]

``--sets foreign`` runs benchmarks/eval_foreign.py instead (generic 4/6/8-motor vehicles).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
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


def run_job(job: dict[str, object], out_dir: str) -> dict[str, object]:
    """Simulate, write, analyze one flight; returns the verdict and the main finding."""
    from quadgs.analyzer.core import analyze
    from quadgs.analyzer.scenarios import commands_for, scenarios

    scen = scenarios()[str(job["script"])]
    from quadgs.simulator.batch import simulate

    heading = float(job.get("heading_deg", 0.0))  # type: ignore[arg-type]
    start = f"_h{heading:g}" if heading else ""
    name = f"{job['kind']}_{job.get('level', 0)}_{job['script']}_{job['seed']}{start}.csv"
    path = Path(out_dir) / name
    cmds = commands_for(scen.schedule, scen.duration_s)
    simulate(
        cmds, scen.duration_s, seed=int(job["seed"]), effects=job["effects"], heading_deg=heading
    ).write_recording(path)
    from quadgs.errors import QuadgsError

    out = dict(job)
    out["file"] = name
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
            "fit_before": f.fit_before.get(f.channel),
            "fit_after": f.fit_after.get(f.channel),
        }
        for f in result.findings
    ]
    out["unexplained"] = len(result.unexplained)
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


def main(argv: list[str] | None = None) -> int:
    rest = list(sys.argv[1:] if argv is None else argv)
    if "--sets" in rest and rest[rest.index("--sets") + 1 :][:1] == ["foreign"]:
        # Vehicles that are not the thesis vehicle: their own set and flags (eval_foreign.py).
        import eval_foreign

        i = rest.index("--sets")
        return eval_foreign.main(rest[:i] + rest[i + 2 :])
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="/tmp/quadgs_eval", help="directory for recordings")
    parser.add_argument("--workers", type=int, default=2, help="processes (at most 2 here)")
    parser.add_argument("--quick", action="store_true", help="10 no-effect flights, no combos")
    parser.add_argument("--reps", type=int, default=1, help="flights per effect and magnitude")
    parser.add_argument("--table-only", action="store_true", help="reprint from results.json")
    parser.add_argument(
        "--only", help="comma-separated effect ids to evaluate (add 'combo' for the combinations)"
    )
    parser.add_argument("--nominal", type=int, help="number of no-effect flights (default 30)")
    args = parser.parse_args(argv)
    only = set(args.only.split(",")) if args.only else None
    if only is not None and not only <= {*EFFECTS, "combo"}:
        parser.error(f"--only: unknown ids {sorted(only - {*EFFECTS, 'combo'})}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results_path = out / "results.json"
    if args.table_only:
        print(table(json.loads(results_path.read_text())))
        return 0
    from tqdm import tqdm

    jobs = plan(args.quick, args.reps, only, args.nominal)
    rows: list[dict[str, object]] = []
    with ProcessPoolExecutor(max_workers=max(1, min(args.workers, 2))) as pool:
        futures = [pool.submit(run_job, job, str(out)) for job in jobs]
        for fut in tqdm(futures, desc="evaluation", unit="flight", file=sys.stderr):
            rows.append(fut.result())
            results_path.write_text(json.dumps(rows, indent=1, default=_jsonable))
    print(table(rows))
    return 0


def _start(row: dict[str, object]) -> float:
    """The start heading [deg] a row's flight was set down at (0: north)."""
    return float(row.get("heading_deg") or 0.0)  # type: ignore[arg-type]


def _jsonable(x: object) -> object:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return str(x)


if __name__ == "__main__":
    sys.exit(main())
