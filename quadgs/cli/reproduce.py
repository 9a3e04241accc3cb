"""``quadgs reproduce [--json OUT.json] [--report DIR] [--seed N]``: the thesis from the model."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from tqdm import tqdm

from quadgs.errors import QuadgsError
from quadgs.reproduce import results as rs
from quadgs.reproduce.estimators import ESTIMATORS
from quadgs.reproduce.scenario import Scenario
from quadgs.simulator.params import NOMINAL


class ReproduceOutputError(QuadgsError, OSError):
    """An output file or directory could not be written."""


class ReproduceArgumentError(QuadgsError, ValueError):
    """A flag's value cannot make the thesis's scenario."""


def _dev(project: float | None, thesis: float | None) -> str:
    if project is None or thesis is None:
        return "     -"
    if thesis == 0:
        return "     -"
    return f"{100 * (project - thesis) / abs(thesis):+6.1f}"


def _num(v: float | None, fmt: str = "8.2f") -> str:
    return " " * int(fmt.split(".")[0]) if v is None else format(v, fmt)


def render(doc: dict[str, Any]) -> str:
    """Plain-text tables of the ``--json`` document, project beside thesis with deviations."""
    out: list[str] = []
    t61 = doc["table_6_1"]
    out.append("Table 6.1: trim per motor                project    thesis   dev %")
    for i, (p, t) in enumerate(zip(t61["project"], t61["thesis"], strict=True)):
        for key in ("pwm0_us", "gain", "pwm_deq_us"):
            out.append(
                f"  M{i + 1} {key:<12}                  {p[key]:9.3f} {t[key]:9.3f}  "
                f"{_dev(p[key], t[key])}"
            )
    t81 = doc["table_8_1"]
    out += ["", "Table 8.1: closed-loop poles of the 12-state LQR (eq 8.5) [rad/s]"]
    out.append("     thesis            project              dev %   (u, v weights 1: dev %)")
    for t, p, d, dv in zip(
        t81["thesis"],
        t81["project"],
        t81["deviation_pct"],
        t81["variant_uv_weight_1"]["deviation_pct"],
        strict=True,
    ):
        out.append(
            f"  {t[0]:+8.2f} {t[1]:+6.2f}j   {p[0]:+9.3f} {p[1]:+7.3f}j   {d:6.2f}   ({dv:5.2f})"
        )
    t82 = doc["table_8_2"]
    out += ["", "Table 8.2: step responses of figure 8.5 [s]   project  thesis  dev %  (motor lag)"]
    for name in ("X", "Y", "Z", "psi"):
        for key, label in (("rise_s", "rise"), ("settling_s", "settling")):
            p = t82["project"][name][key]
            t = t82["thesis"][name][key]
            lag = t82["project_with_motor_lag"][name][key]
            out.append(
                f"  {name:<4} {label:<8}                            {_num(p, '6.2f')}  "
                f"{t:6.2f} {_dev(p, t)}  ({_num(lag, '5.2f')})"
            )
    out += ["  " + note for note in t82["notes"]]
    for key, title in (("table_9_1", "Table 9.1"), ("table_9_2", "Table 9.2")):
        table = doc[key]
        out += [
            "",
            f"{title}: estimation error (estimate - truth)",
            f"  {'estimator':<28} {'angle':<6} {'MSE deg^2 project/thesis':>26} "
            f"{'std deg':>15} {'mean deg':>15}",
        ]
        for name, angles in table["project"].items():
            for a in ("phi", "theta", "psi"):
                pa = angles[a]
                ta = table["thesis"].get(name, {}).get(a)
                label = ESTIMATORS[name].label if a == "phi" else ""
                if ta is None:
                    cells = (
                        f"{pa['mse']:12.2f} /      - {pa['std']:7.2f} /    -"
                        f" {pa['mean']:+7.2f} /    -"
                    )
                else:
                    cells = (
                        f"{pa['mse']:12.2f} / {ta['mse']:6.2f} {pa['std']:7.2f} / {ta['std']:4.2f}"
                        f" {pa['mean']:+7.2f} / {ta['mean']:4.2f}"
                    )
                out.append(f"  {label:<28} {a:<6} {cells}")
        if key == "table_9_2":
            out.append("  (the EKF with bias states of eq 9.16 has no published row)")
    ranking = doc["estimators"]["ranking"]
    oom = doc["estimators"]["order_of_magnitude"]
    out += ["", "Estimator ranking by MSE (worst first), project vs thesis:"]
    for angle, r in ranking.items():
        out.append(
            f"  {angle:<5} {r['pairs_in_thesis_order']}/{r['pairs']} pairs in the thesis's order"
            + (
                "; swapped: " + ", ".join(f"{a} vs {b}" for a, b in r["swapped"])
                if r["swapped"]
                else ""
            )
        )
    outside = [
        f"{n} {a} (x{v['mse_ratio']:.1f})"
        for n, d in oom.items()
        for a, v in d.items()
        if not v["within_10x"]
    ]
    out.append(
        "  MSE within a factor 10 of the thesis: "
        + ("all" if not outside else "all but " + ", ".join(outside))
    )
    out += ["  " + note for note in doc["estimators"]["notes"]]
    obs = doc["observability"]
    out += [
        "",
        "Observability (6.3)          project                                  thesis",
    ]
    for kind in ("forces", "gravity"):
        p, t = obs["project"][kind], obs["thesis"][kind]
        out.append(
            f"  eq {'6.7' if kind == 'forces' else '6.8'} ({kind:<7}) rank {p['rank']} "
            f"{', '.join(p['states']):<34} rank {t['rank']} {', '.join(t['states'])}"
        )
    out.append(
        f"  controllable: project {obs['project']['fully_controllable']} "
        f"(rank {obs['project']['controllability_rank']}), "
        f"thesis {obs['thesis']['fully_controllable']}"
    )
    dl = doc["discrete_lqr"]["project"]
    out += [
        "",
        "Discrete 8-state LQR (eq 10.1, 10.3, T = 0.02 s) against the A.4 gains:",
        "  lqrd: largest deviation over gains above 1: "
        f"{dl['lqrd_max_deviation_pct_above_1']:.2f} %",
        f"  plain dlqr (no cross term): {dl['plain_dlqr_max_deviation_pct_above_1']:.2f} %",
        f"  closed-loop poles: largest modulus {dl['max_pole_modulus']:.4f} "
        f"(inside the unit circle: {dl['inside_unit_circle']}; thesis: True)",
        "  (per-gain table: quadgs design)",
    ]
    return "\n".join(out)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``quadgs reproduce``."""
    parser.add_argument("--json", type=Path, metavar="OUT.json", help="write the results as JSON")
    parser.add_argument(
        "--report", type=Path, metavar="DIR", help="write figures 8.5, 9.3, 9.4, 9.8, 10.5 as PNG"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    parser.add_argument(
        "--duration",
        type=float,
        default=Scenario().duration_s,
        help="length of the chapter-9 flight [s] (default: the thesis's 50)",
    )


def run(args: argparse.Namespace) -> int:
    """Regenerate the thesis's results, print them, optionally write JSON and figures."""
    if not args.duration > 36.0:
        raise ReproduceArgumentError(
            f"--duration {args.duration}: the flight must outlast its last step (26 s) by 10 s"
        )
    if args.json is not None and not args.json.parent.is_dir():
        raise ReproduceOutputError(f"cannot write {args.json}: no directory {args.json.parent}")
    if args.report is not None and args.report.exists() and not args.report.is_dir():
        raise ReproduceOutputError(f"--report {args.report}: exists and is not a directory")
    scenario = Scenario(duration_s=args.duration)
    with tqdm(total=rs.work_units(scenario), desc="reproduce", unit="sample", leave=False) as bar:
        rep = rs.reproduce(NOMINAL, scenario, args.seed, bar.update)
    doc = rs.to_json(rep, NOMINAL)
    print(render(doc))
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        except OSError as exc:
            raise ReproduceOutputError(f"cannot write {args.json}: {exc.strerror or exc}") from exc
    if args.report is not None:
        from quadgs.reproduce.report import write_report

        try:
            paths = write_report(rep, args.report)
        except OSError as exc:
            raise ReproduceOutputError(
                f"cannot write the report under {args.report}: {exc.strerror or exc}"
            ) from exc
        print(f"\nfigures: {', '.join(str(p) for p in paths)}")
    return 0
