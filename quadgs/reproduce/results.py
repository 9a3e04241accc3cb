"""The thesis's results regenerated from the project's model, each beside the published value.

:func:`reproduce` returns a :class:`Reproduction` (numbers and the series the figures
need); :func:`to_json` turns it into the ``quadgs reproduce --json`` document, whose tables
each hold ``project`` and ``thesis`` side by side. Nothing here prints or plots.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadgs.reproduce import estimators as est
from quadgs.reproduce import scenario as sc
from quadgs.reproduce import thesis_values as tv
from quadgs.simulator import design as dz
from quadgs.simulator.params import NOMINAL, VehicleParams

ANGLES = ("phi", "theta", "psi")
#: Which thesis table each estimator belongs to.
TABLE_9_1_ESTIMATORS = ("first_complementary", "passive_complementary", "passive_bias")
TABLE_9_2_ESTIMATORS = ("linear_kalman", "improved_kalman", "ekf", "ekf_bias")


@dataclass(frozen=True)
class ErrorStats:
    """Estimation error of one angle [deg^2, deg, deg]: MSE, std and mean (estimate - truth)."""

    mse: float
    std: float
    mean: float

    def as_dict(self) -> dict[str, float]:
        """``{"mse", "std", "mean"}``."""
        return {"mse": self.mse, "std": self.std, "mean": self.mean}


def error_stats(estimate_rad: np.ndarray, truth_rad: np.ndarray) -> dict[str, ErrorStats]:
    """Per-angle error statistics of (n, 3) attitude series [rad]; errors wrapped to +-180 deg."""
    err = np.degrees(est.wrap_angle(np.asarray(estimate_rad) - np.asarray(truth_rad)))
    return {
        a: ErrorStats(
            float(np.mean(err[:, i] ** 2)), float(np.std(err[:, i])), float(np.mean(err[:, i]))
        )
        for i, a in enumerate(ANGLES)
    }


@dataclass(frozen=True)
class Reproduction:
    """Everything ``quadgs reproduce`` computes.

    Attributes
    ----------
    design : simulator.design.Design
        Trim, linearizations and gains.
    scenario : reproduce.scenario.Scenario
        The chapter-8/9 flight's definition.
    flight : reproduce.scenario.Flight
        The ideal closed-loop flight (figure 8.5).
    steps : dict
        Table 8.2 of the flight (eq 8.5 as printed, ideal motors).
    steps_with_motor_lag : dict
        The same with the motors' 0.162 s lag.
    samples : reproduce.scenario.SensorSamples
        The chapter-9 sensor readings.
    estimates : dict of name -> ndarray (n, 3)
        Each estimator's attitude [rad].
    stats : dict of name -> dict of angle -> ErrorStats
        Tables 9.1 / 9.2 of the project.
    discrete_response : dict of str -> (t, y)
        Figure 10.5: the 8-state lqrd closed loop from single initial conditions.
    seed : int
        The sensor noise's seed.
    """

    design: dz.Design
    scenario: sc.Scenario
    flight: sc.Flight
    steps: dict[str, sc.StepMetrics]
    steps_with_motor_lag: dict[str, sc.StepMetrics]
    samples: sc.SensorSamples
    estimates: dict[str, np.ndarray]
    stats: dict[str, dict[str, ErrorStats]]
    discrete_response: dict[str, tuple[np.ndarray, np.ndarray]]
    seed: int


#: Initial conditions of figure 10.5 (10.1.1: 0.2 rad on each angle, 2 m for the height
#: against a 1 m reference), each tried on its own: (label, index in the 8-state, offset).
DISCRETE_INITIAL_CONDITIONS = (
    ("phi", 5, 0.2),
    ("theta", 6, 0.2),
    ("psi", 7, 0.2),
    ("height", 4, -1.0),
)


def discrete_response(
    design: dz.Design, duration_s: float = 10.0
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Figure 10.5: ``x_{k+1} = (Ad - Bd K) x_k`` of eq 10.1 with the lqrd gains.

    Returns
    -------
    dict
        label -> (times [s], that state's deviation; the height as height [m] over 1 m).
    """
    closed = design.Ad8 - design.Bd8 @ design.K8_lqrd
    n = round(duration_s / design.period_s) + 1
    t = np.arange(n) * design.period_s
    out = {}
    for label, index, offset in DISCRETE_INITIAL_CONDITIONS:
        x = np.zeros(8)
        x[index] = offset
        ys = np.empty(n)
        for k in range(n):
            ys[k] = x[index]
            x = closed @ x
        out[label] = (t, 1.0 - ys if label == "height" else ys)
    return out


def reproduce(
    params: VehicleParams = NOMINAL,
    scenario: sc.Scenario | None = None,
    seed: int = 0,
    progress: Callable[[int], None] | None = None,
) -> Reproduction:
    """Regenerate the thesis's results for ``params``.

    Parameters
    ----------
    params : VehicleParams
        The vehicle.
    scenario : Scenario, optional
        The chapter-8/9 flight (the default's 50 s; shorten it for quick checks).
    seed : int
        Seed of the sensor noise.
    progress : callable, optional
        Called with units of work done: one per flight sample, then one per sample per
        estimator (total ``work_units(scenario)``).

    Returns
    -------
    Reproduction
        See :class:`Reproduction`.
    """
    scenario = sc.Scenario() if scenario is None else scenario
    design = dz.design(params)
    flight = sc.fly(scenario, params, progress)
    lagged = sc.fly(
        sc.Scenario(
            duration_s=scenario.duration_s,
            dt_s=scenario.dt_s,
            sample_period_s=scenario.sample_period_s,
            steps=scenario.steps,
            motor_lag=True,
            lqr_q=scenario.lqr_q,
        ),
        params,
    )
    samples = sc.sense(flight, params, seed)
    truth = flight.state[:, 9:12]
    estimates, stats = {}, {}
    for name in est.ESTIMATORS:
        series = est.run_on_arrays(
            est.make_estimator(name, params),
            samples.t_s,
            samples.gyro_radps,
            samples.accel_mps2,
            samples.heading_rad,
            samples.pwm_us,
        )
        estimates[name] = series
        stats[name] = error_stats(series, truth)
        if progress is not None:
            progress(len(samples.t_s))
    return Reproduction(
        design=design,
        scenario=scenario,
        flight=flight,
        steps=sc.table_8_2(flight, scenario),
        steps_with_motor_lag=sc.table_8_2(lagged, scenario),
        samples=samples,
        estimates=estimates,
        stats=stats,
        discrete_response=discrete_response(design),
        seed=seed,
    )


def work_units(scenario: sc.Scenario) -> int:
    """Total progress units :func:`reproduce` reports for ``scenario``."""
    return scenario.n_samples * (1 + len(est.ESTIMATORS))


def _ratio(project: float, thesis: float) -> float | None:
    return None if thesis == 0 else project / thesis


def mse_ranking(stats: dict[str, dict[str, Any]], names: tuple[str, ...], angle: str) -> list[str]:
    """``names`` sorted by their MSE on ``angle``, worst first."""
    return sorted(names, key=lambda n: -stats[n][angle]["mse"])


def ranking_agreement(
    project: dict[str, dict[str, Any]], thesis: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    """Per angle: both rankings by MSE and the pairs of estimators they order differently."""
    names = tuple(n for n in thesis if n in project)
    out: dict[str, Any] = {}
    for angle in ANGLES:
        swapped = []
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                t = thesis[a][angle]["mse"] - thesis[b][angle]["mse"]
                p = project[a][angle]["mse"] - project[b][angle]["mse"]
                if t * p < 0:
                    swapped.append([a, b])
        n_pairs = len(names) * (len(names) - 1) // 2
        out[angle] = {
            "project": mse_ranking(project, names, angle),
            "thesis": mse_ranking(thesis, names, angle),
            "pairs_in_thesis_order": n_pairs - len(swapped),
            "pairs": n_pairs,
            "swapped": swapped,
        }
    return out


def order_of_magnitude(
    project: dict[str, dict[str, Any]], thesis: dict[str, dict[str, Any]]
) -> dict[str, dict[str, Any]]:
    """Per estimator and angle: MSE ratio project / thesis and whether it is within 10x."""
    out: dict[str, dict[str, Any]] = {}
    for name, angles in thesis.items():
        if name not in project:
            continue
        out[name] = {}
        for angle in ANGLES:
            r = project[name][angle]["mse"] / angles[angle]["mse"]
            out[name][angle] = {"mse_ratio": r, "within_10x": bool(0.1 <= r <= 10.0)}
    return out


#: Why the stochastic results differ where they do (measured with seed 0; see the report).
STOCHASTIC_NOTES = (
    "The thesis's covariance conversion (eq 9.11) and part of its filters' formulas were lost "
    "in extraction; the project uses Q_d = Q T, R_d = R / T with R in SI units.",
    "linear_kalman: its rate states follow the biased gyros within about 0.3 s (R of the "
    "gyros is small against Q's 0.001), and the accelerometers then correct the angles only "
    "with a time constant near 1 s, so the mean error grows with the ramp (about 9 deg "
    "against the thesis's 0.4 to 2.6); with R_d = R (no division by T) its MSE drops to "
    "12 to 15 deg^2, the thesis's order.",
    "improved_kalman and ekf are one filter for phi and theta (the EKF linearizes only the "
    "compass output, algorithm 9.3), so the project cannot separate them there; the thesis "
    "reports the EKF 15 to 25 % better on phi and theta.",
    "The thesis's mean errors are all positive (magnitudes, or signed means that happen to "
    "be positive); the project's are signed: compare their sizes.",
    "first_complementary: its psi error is dominated by the jumps where the gyro-integrated "
    "yaw (the 0.93 (deg/s)/s ramp integrates to more than 1000 deg in 50 s) wraps through "
    "atan2: how many jumps land in the run decides the MSE, so only the order of magnitude "
    "is meaningful.",
)


#: Why table 8.2's Z differs (measured; see tests/test_reproduce_tables.py).
TABLE_8_2_NOTES = (
    "Step times are read off figure 8.5's axes (Z at 0 s, psi at 6 s, X at 16 s, Y at 26 s).",
    "Z: the thesis's own height poles of table 8.1 (-1.06 +- 0.96j) give a 90 % rise of 1.93 s "
    "and a 2 % settling of 4.06 s as a second-order step, so its 1.58 s and 2.70 s cannot come "
    "from that linear loop; the project's 2.00 s and 3.74 s can. With the 0.162 s motor lag "
    "the project gets 1.82 s and 2.20 s.",
)


def _steps_json(steps: dict[str, sc.StepMetrics]) -> dict[str, dict[str, float | None]]:
    def clean(v: float) -> float | None:
        return None if math.isnan(v) else v

    return {
        k: {"rise_s": clean(m.rise_s), "settling_s": clean(m.settling_s)} for k, m in steps.items()
    }


def _stats_json(rep: Reproduction, names: tuple[str, ...]) -> dict[str, Any]:
    return {n: {a: rep.stats[n][a].as_dict() for a in ANGLES} for n in names}


def _pct(project: float, thesis: float) -> float:
    return 100.0 * (project - thesis) / abs(thesis)


def to_json(rep: Reproduction, params: VehicleParams = NOMINAL) -> dict[str, Any]:
    """The ``quadgs reproduce --json`` document: every table with ``project`` and ``thesis``."""
    d = rep.design
    trim = d.trim
    t61_project = [
        {
            "pwm0_us": trim.pwm0_us[i],
            "gain": trim.gain_radps_per_us[i],
            "pwm_deq_us": trim.pwm_deq_us[i],
        }
        for i in range(4)
    ]
    t61_thesis = [{"pwm0_us": a, "gain": b, "pwm_deq_us": c} for a, b, c in tv.TABLE_6_1]
    thesis_poles = np.array(tv.TABLE_8_1)
    thesis_complex = thesis_poles[:, 0] + 1j * thesis_poles[:, 1]
    matched = dz.match_poles(d.poles12, thesis_complex)
    variant = dz.match_poles(dz.variant_poles(params, dz.Q_TABLE_8_1_VARIANT), thesis_complex)
    lin = d.analytic
    rank_f, seen_f = dz.observable_states(lin.A, lin.C_forces)
    rank_g, seen_g = dz.observable_states(lin.A, lin.C_gravity)
    K_a4 = np.array(params.firmware.gains)
    big = np.abs(K_a4) > 1.0
    p91 = _stats_json(rep, TABLE_9_1_ESTIMATORS)
    p92 = _stats_json(rep, TABLE_9_2_ESTIMATORS)
    all_project = {**p91, **p92}
    all_thesis = {**tv.TABLE_9_1, **tv.TABLE_9_2}
    return {
        "format": "quadgs-reproduce/1",
        "seed": rep.seed,
        "table_6_1": {
            "project": t61_project,
            "thesis": t61_thesis,
            "deviation_pct": [
                {k: _pct(p[k], t[k]) for k in t}
                for p, t in zip(t61_project, t61_thesis, strict=True)
            ],
        },
        "eq_6_7b": {
            "project": lin.B.tolist(),
            "thesis": [list(r) for r in tv.EQ_6_7B],
            "numerical_max_abs_difference": float(np.abs(d.numerical.B - lin.B).max()),
            "plant_max_abs_difference": float(np.abs(d.plant_B - lin.B).max()),
        },
        "table_8_1": {
            "project": [[float(p.real), float(p.imag)] for p in matched],
            "thesis": thesis_poles.tolist(),
            "deviation_pct": (
                100 * np.abs(matched - thesis_complex) / np.abs(thesis_complex)
            ).tolist(),
            "weights": list(dz.Q_EQ_8_5),
            "variant_uv_weight_1": {
                "project": [[float(p.real), float(p.imag)] for p in variant],
                "deviation_pct": (
                    100 * np.abs(variant - thesis_complex) / np.abs(thesis_complex)
                ).tolist(),
                "note": "eq 8.5 with the u, v weights 1 instead of 5 reproduces table 8.1's "
                "slow poles; the printed weights reproduce table 8.2",
            },
        },
        "table_8_2": {
            "project": _steps_json(rep.steps),
            "thesis": tv.TABLE_8_2,
            "project_with_motor_lag": _steps_json(rep.steps_with_motor_lag),
            "notes": list(TABLE_8_2_NOTES),
            "steps": [
                {"name": s.name, "time_s": s.time_s, "initial": s.initial, "final": s.final}
                for s in rep.scenario.steps
            ],
        },
        "table_9_1": {"project": p91, "thesis": tv.TABLE_9_1},
        "table_9_2": {"project": p92, "thesis": tv.TABLE_9_2},
        "estimators": {
            "ranking": ranking_agreement(all_project, all_thesis),
            "order_of_magnitude": order_of_magnitude(all_project, all_thesis),
            "notes": list(STOCHASTIC_NOTES),
            "gyro_bias_ramp_degps_per_s": list(sc.GYRO_BIAS_RAMP_DEGPS_PER_S),
            "duration_s": rep.scenario.duration_s,
        },
        "observability": {
            "project": {
                "forces": {"rank": rank_f, "states": [dz.STATE_NAMES[i] for i in seen_f]},
                "gravity": {"rank": rank_g, "states": [dz.STATE_NAMES[i] for i in seen_g]},
                "controllability_rank": dz.controllability_rank(lin.A, lin.B),
                "fully_controllable": dz.controllability_rank(lin.A, lin.B) == 12,
            },
            "thesis": {
                "forces": {
                    "rank": len(tv.OBSERVABLE_STATES["forces"]),
                    "states": list(tv.OBSERVABLE_STATES["forces"]),
                },
                "gravity": {
                    "rank": len(tv.OBSERVABLE_STATES["gravity"]),
                    "states": list(tv.OBSERVABLE_STATES["gravity"]),
                },
                "fully_controllable": tv.FULLY_CONTROLLABLE,
            },
        },
        "discrete_lqr": {
            "project": {
                "lqrd_gains": d.K8_lqrd.tolist(),
                "plain_dlqr_gains": d.K8_dlqr.tolist(),
                "lqrd_max_deviation_pct_above_1": float(
                    np.abs(100 * (d.K8_lqrd - K_a4) / np.abs(K_a4))[big].max()
                ),
                "plain_dlqr_max_deviation_pct_above_1": float(
                    np.abs(100 * (d.K8_dlqr - K_a4) / np.abs(K_a4))[big].max()
                ),
                "poles": [[float(p.real), float(p.imag)] for p in d.poles8_lqrd],
                "max_pole_modulus": float(np.abs(d.poles8_lqrd).max()),
                "inside_unit_circle": bool(np.abs(d.poles8_lqrd).max() < 1.0),
            },
            "thesis": {
                "gains_a4": K_a4.tolist(),
                "inside_unit_circle": True,
            },
        },
    }
