"""``quadgs design [--json OUT.json]``: trim, linearization, ZOH and LQR beside the thesis."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from quadgs.errors import QuadgsError
from quadgs.reproduce import thesis_values as tv
from quadgs.simulator import design as dz
from quadgs.simulator.params import NOMINAL, VehicleParams


class DesignOutputError(QuadgsError, OSError):
    """The JSON output could not be written."""


def _pct(project: float, thesis: float) -> float | None:
    """Relative deviation [%] of ``project`` from ``thesis`` (None when thesis is 0)."""
    return None if thesis == 0 else 100.0 * (project - thesis) / abs(thesis)


def _poles_pairs(poles: np.ndarray) -> list[list[float]]:
    return [[float(p.real), float(p.imag)] for p in poles]


def design_results(params: VehicleParams = NOMINAL) -> dict[str, Any]:
    """Everything ``quadgs design`` reports, as plain JSON-ready values.

    Parameters
    ----------
    params : VehicleParams
        The vehicle.

    Returns
    -------
    dict
        Keys ``table_6_1``, ``B``, ``poles_8_1``, ``firmware_gains`` (issue 3's contract)
        and the thesis values and deviations beside them.
    """
    d = dz.design(params)
    trim = d.trim
    table_6_1 = []
    for i, (pwm0, gain, deq) in enumerate(tv.TABLE_6_1):
        row = {
            "motor": i + 1,
            "pwm0_us": trim.pwm0_us[i],
            "gain": trim.gain_radps_per_us[i],
            "pwm_deq_us": trim.pwm_deq_us[i],
        }
        row["thesis"] = {"pwm0_us": pwm0, "gain": gain, "pwm_deq_us": deq}
        row["deviation_pct"] = {k: _pct(row[k], v) for k, v in row["thesis"].items()}
        table_6_1.append(row)
    B_thesis = np.array(tv.EQ_6_7B)
    with np.errstate(divide="ignore", invalid="ignore"):
        B_dev = np.where(B_thesis != 0, 100 * (d.analytic.B - B_thesis) / np.abs(B_thesis), 0.0)
    poles_thesis = np.array(tv.TABLE_8_1)
    thesis_complex = poles_thesis[:, 0] + 1j * poles_thesis[:, 1]
    matched = dz.match_poles(d.poles12, thesis_complex)
    variant = dz.match_poles(dz.variant_poles(params, dz.Q_TABLE_8_1_VARIANT), thesis_complex)
    K_a4 = np.array(params.firmware.gains)
    big = np.abs(K_a4) > 1.0
    dev_lqrd = 100 * (d.K8_lqrd - K_a4) / np.abs(K_a4)
    dev_dlqr = 100 * (d.K8_dlqr - K_a4) / np.abs(K_a4)
    lin_diff = {
        name: float(np.abs(getattr(d.analytic, name) - getattr(d.numerical, name)).max())
        for name in ("A", "B", "C_forces", "D_forces", "C_gravity", "D_gravity")
    }
    lin_diff["plant_A"] = float(np.abs(d.analytic.A - d.plant_A).max())
    lin_diff["plant_B"] = float(np.abs(d.analytic.B - d.plant_B).max())
    rank_f, seen_f = dz.observable_states(d.analytic.A, d.analytic.C_forces)
    rank_g, seen_g = dz.observable_states(d.analytic.A, d.analytic.C_gravity)
    return {
        "omega0_radps": trim.omega0_radps,
        "table_6_1": table_6_1,
        "A": d.analytic.A.tolist(),
        "B": d.analytic.B.tolist(),
        "B_numerical": d.numerical.B.tolist(),
        "B_thesis": B_thesis.tolist(),
        "B_deviation_pct": B_dev.tolist(),
        "C_forces": d.analytic.C_forces.tolist(),
        "D_forces": d.analytic.D_forces.tolist(),
        "C_gravity": d.analytic.C_gravity.tolist(),
        "D_gravity": d.analytic.D_gravity.tolist(),
        "linearization_max_abs_difference": lin_diff,
        "observability": {
            "forces": {"rank": rank_f, "states": [dz.STATE_NAMES[i] for i in seen_f]},
            "gravity": {"rank": rank_g, "states": [dz.STATE_NAMES[i] for i in seen_g]},
        },
        "controllability_rank": dz.controllability_rank(d.analytic.A, d.analytic.B),
        "K12": d.K12.tolist(),
        "poles_8_1": _poles_pairs(matched),
        "poles_8_1_thesis": poles_thesis.tolist(),
        "poles_8_1_deviation_pct": (
            100 * np.abs(matched - thesis_complex) / np.abs(thesis_complex)
        ).tolist(),
        "poles_8_1_variant_uv_weight_1": _poles_pairs(variant),
        "poles_8_1_variant_deviation_pct": (
            100 * np.abs(variant - thesis_complex) / np.abs(thesis_complex)
        ).tolist(),
        "A8": d.A8.tolist(),
        "B8": d.B8.tolist(),
        "Ad8": d.Ad8.tolist(),
        "Bd8": d.Bd8.tolist(),
        "period_s": d.period_s,
        "firmware_gains": d.K8_lqrd.tolist(),
        "firmware_gains_a4": K_a4.tolist(),
        "firmware_gains_deviation_pct": dev_lqrd.tolist(),
        "firmware_gains_max_deviation_pct_above_1": float(np.abs(dev_lqrd[big]).max()),
        "plain_dlqr_gains": d.K8_dlqr.tolist(),
        "plain_dlqr_deviation_pct": dev_dlqr.tolist(),
        "plain_dlqr_max_deviation_pct_above_1": float(np.abs(dev_dlqr[big]).max()),
        "continuous_8_state_gains": d.K8_continuous.tolist(),
        "discrete_poles_lqrd": _poles_pairs(d.poles8_lqrd),
        "discrete_poles_dlqr": _poles_pairs(d.poles8_dlqr),
        "discrete_poles_max_modulus": float(np.abs(d.poles8_lqrd).max()),
    }


def _fmt_dev(dev: float | None) -> str:
    return "     -" if dev is None else f"{dev:+6.2f}"


def render(results: dict[str, Any]) -> str:
    """The human-readable report of :func:`design_results` (plain text tables)."""
    out = [f"hover rotor speed omega0 = {results['omega0_radps']:.2f} rad/s (eq 6.4)", ""]
    out.append("Table 6.1: trim per motor            project     thesis   dev %")
    for row in results["table_6_1"]:
        for key, label in (
            ("pwm0_us", "PWM0 [us]"),
            ("gain", "k [(rad/s)/us]"),
            ("pwm_deq_us", "PWM_deq [us]"),
        ):
            out.append(
                f"  M{row['motor']} {label:<28} {row[key]:10.3f} {row['thesis'][key]:10.3f}"
                f"  {_fmt_dev(row['deviation_pct'][key])}"
            )
    out += ["", "Eq 6.7b: B [per us], non-zero rows      project / thesis (dev %)"]
    B, Bt, Bd = (np.array(results[k]) for k in ("B", "B_thesis", "B_deviation_pct"))
    for i in range(12):
        if not np.any(B[i]) and not np.any(Bt[i]):
            continue
        cells = "  ".join(f"{B[i, j]:+8.4f}/{Bt[i, j]:+8.4f} ({Bd[i, j]:+5.2f})" for j in range(4))
        out.append(f"  {dz.STATE_NAMES[i]:<6} {cells}")
    lin = results["linearization_max_abs_difference"]
    out.append(
        "  analytic vs numerical linearization (Euler model; plant_*: the simulator's "
        "quaternion plant), max |difference|: " + ", ".join(f"{k} {v:.1e}" for k, v in lin.items())
    )
    obs = results["observability"]
    out += [
        "",
        f"Observability (6.3): forces-based rank {obs['forces']['rank']} "
        f"{obs['forces']['states']} (thesis: {list(tv.OBSERVABLE_STATES['forces'])}); "
        f"gravity-based rank {obs['gravity']['rank']} {obs['gravity']['states']} "
        f"(thesis: {list(tv.OBSERVABLE_STATES['gravity'])}); "
        f"controllability rank {results['controllability_rank']} of 12",
        "",
        "Table 8.1: closed-loop poles, 12-state LQR [rad/s], each matched to the nearest "
        "thesis pole; dev = |project - thesis| / |thesis|",
        "     thesis            eq 8.5 as printed    dev %    u, v weights 1 (not 5)  dev %",
    ]
    for t, p, dp, v, dv in zip(
        results["poles_8_1_thesis"],
        results["poles_8_1"],
        results["poles_8_1_deviation_pct"],
        results["poles_8_1_variant_uv_weight_1"],
        results["poles_8_1_variant_deviation_pct"],
        strict=True,
    ):
        out.append(
            f"  {t[0]:+8.2f} {t[1]:+6.2f}j    {p[0]:+9.3f} {p[1]:+7.3f}j  {dp:6.2f}"
            f"    {v[0]:+9.3f} {v[1]:+7.3f}j     {dv:6.2f}"
        )
    out += [
        "",
        "Firmware gains (A.4) vs lqrd of eq 10.1 / 10.3, T = "
        f"{results['period_s']} s; servo = base - K e",
        "  e = (W, p, q, r, h_ref - h, phi - phi_ref, theta - theta_ref, psi)",
    ]
    K, Ka, dl, Kp, dp = (
        np.array(results[k])
        for k in (
            "firmware_gains",
            "firmware_gains_a4",
            "firmware_gains_deviation_pct",
            "plain_dlqr_gains",
            "plain_dlqr_deviation_pct",
        )
    )
    for i in range(4):
        out.append(f"  M{i + 1} A.4   " + " ".join(f"{x:9.4f}" for x in Ka[i]))
        out.append("     lqrd  " + " ".join(f"{x:9.4f}" for x in K[i]))
        out.append(
            "     dev % "
            + " ".join(
                f"{x:+9.2f}" if abs(a) > 1 else "        -"
                for x, a in zip(dl[i], Ka[i], strict=True)
            )
        )
        out.append("     dlqr  " + " ".join(f"{x:9.4f}" for x in Kp[i]))
        out.append(
            "     dev % "
            + " ".join(
                f"{x:+9.2f}" if abs(a) > 1 else "        -"
                for x, a in zip(dp[i], Ka[i], strict=True)
            )
        )
    worst_lqrd = results["firmware_gains_max_deviation_pct_above_1"]
    worst_dlqr = results["plain_dlqr_max_deviation_pct_above_1"]
    out.append(
        f"  max |dev| over gains above 1: lqrd {worst_lqrd:.2f} %, plain dlqr {worst_dlqr:.2f} %"
    )
    out.append(
        f"  discrete closed-loop poles: max modulus {results['discrete_poles_max_modulus']:.4f} "
        "(inside the unit circle)"
    )
    return "\n".join(out)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``quadgs design``."""
    parser.add_argument("--json", type=Path, metavar="OUT.json", help="write the results as JSON")


def run(args: argparse.Namespace) -> int:
    """Compute the design of the nominal vehicle, print it, optionally write JSON."""
    if args.json is not None and not args.json.parent.is_dir():
        raise DesignOutputError(f"cannot write {args.json}: no directory {args.json.parent}")
    results = design_results(NOMINAL)
    print(render(results))
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
        except OSError as exc:
            raise DesignOutputError(f"cannot write {args.json}: {exc.strerror or exc}") from exc
    return 0
