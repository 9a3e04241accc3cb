"""Effects on a vehicle that is not the thesis vehicle, judged against its identified model.

The nominal model is identified from the data (:mod:`quadgs.analyzer.identified`): from this
flight, or from a reference flight of the same vehicle. Each left-out effect is a candidate
with its own regressor; one is accepted when its parameter is material, its robust z above
:data:`Z_MIN` and it predicts held-out time blocks better than the nominal model (blocked
cross-validation: :data:`BLOCK_S` blocks dealt out to :data:`FOLDS` folds). The result is the same
``quadrec-analysis/1`` object as for the thesis vehicle, located in the imported time base.

Candidates (all judged on airborne samples):

- weak motor: the time-mean of the moments the motors make must vanish on a healthy vehicle
  (the angular rate ends where it started). A motor that makes less thrust than its command
  says leaves a mean moment along its own arm *and* of its own yaw sign; a centre-of-mass
  offset leaves one without yaw, a yaw trim one without roll and pitch. Flown hard or gently,
  the balance holds, so an aggressive healthy flight is not a motor fault.
- battery sag: thrust per command falls with ``(V / V_0)^2`` when the log has the voltage,
  else with the energy drawn so far.
- ground effect: thrust per command rises as ``1 / (1 - a / h^2)`` near the floor.
- mass change: thrust per command at take-off against the reference flight's.
- drag: the body-horizontal specific force goes with ``-d v`` (rotor drag).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from quadgs.analyzer.errors import AnalysisError
from quadgs.analyzer.foreign import NO_MODEL, ForeignAnalysis, analyze_foreign
from quadgs.analyzer.identified import (
    G_MPS2,
    IdentifiedVehicle,
    Samples,
    geometry_of,
    identify,
    lagged_square,
    samples_of,
)
from quadgs.analyzer.result import Finding
from quadgs.importers.table import FlightTable

#: Contiguous pieces of the flight for the held-out test.
FOLDS = 5
#: Smallest robust z of an accepted parameter.
Z_MIN = 5.0
#: Smallest material size of each effect's parameter.
MATERIAL = {
    "weak_motor": 0.08,
    "battery_sag": 0.02,
    "ground_effect": 0.015,
    "mass_change": 0.03,
    "drag": 0.05,
}
#: Block length [s] for the moment balance and the mismatch windows.
BLOCK_S = 2.0
#: A motor command at or above this is saturated [-].
SATURATED = 0.98


@dataclass
class _Fit:
    """One vertical-channel model: specific thrust = k S sag(b, x) g(a, h)."""

    k: float
    b: float
    a: float
    se_k: float
    se_b: float
    se_a: float
    sse: float
    quadratic: bool

    def factor(self, x: np.ndarray | None, h: np.ndarray | None) -> np.ndarray | float:
        """sag(b, x) g(a, h) (1 where a term is left out)."""
        return _sag_factor(x, self.b, self.quadratic) * (
            _ge_factor(h, self.a) if h is not None else 1.0
        )


def _sag_factor(x: np.ndarray | None, b: float, quadratic: bool) -> np.ndarray | float:
    """Thrust per command left by the battery: ``1 + b x`` for ``x = (V / V_0)^2 - 1``, or
    ``(1 - b q)^2`` for the energy drawn ``q`` (0 at the start, 1 at the end) when the log
    has no voltage (the voltage falls about linearly with charge; thrust goes with its
    square)."""
    if x is None:
        return 1.0
    return (1.0 - b * x) ** 2 if quadratic else 1.0 + b * x


def _blocks(t_s: np.ndarray, rows: np.ndarray, n: int) -> list[np.ndarray]:
    """``n`` contiguous pieces of equal duration of the given rows."""
    t = t_s[rows]
    edges = np.linspace(t[0], t[-1] + 1e-9, n + 1)
    return [rows[(t >= edges[i]) & (t < edges[i + 1])] for i in range(n)]


def _folds(t_s: np.ndarray, n: int) -> list[np.ndarray]:
    """Positions (into ``t_s``) of ``n`` held-out folds: :data:`BLOCK_S` blocks of time dealt
    out in turn, so that every fold spans the flight (an effect seen only at its end, like a
    low hover before landing, is never extrapolated from the rest) while neighbouring,
    correlated samples stay together."""
    block = np.floor((t_s - t_s[0]) / BLOCK_S).astype(int)
    return [np.flatnonzero(block % n == k) for k in range(n)]


def _ge_factor(h: np.ndarray, a: float) -> np.ndarray:
    x = a / np.maximum(h, 0.05) ** 2
    return 1.0 / (1.0 - np.minimum(x, 0.5))


def _vertical_fit(
    y: np.ndarray, S: np.ndarray, x: np.ndarray | None, h: np.ndarray | None, quadratic: bool
) -> _Fit:
    """Least squares of ``y = k S sag(b, x) g(a, h)``; ``x`` or ``h`` None leaves it out.

    ``k`` is linear and profiled out; ``b`` and ``a`` are searched within physical bounds,
    their standard errors from the curvature of the residual sum of squares, inflated for
    correlated residuals.
    """
    names = [n for n, v in (("b", x), ("a", h)) if v is not None]

    def profile(theta: np.ndarray) -> tuple[float, float, np.ndarray]:
        p = dict(zip(names, theta, strict=True))
        z = S * _sag_factor(x, p.get("b", 0.0), quadratic)
        if h is not None:
            z = z * _ge_factor(h, p["a"])
        k = float(z @ y / (z @ z))
        e = y - k * z
        return k, float(e @ e), z

    bounds = {"b": (-0.5, 0.9) if quadratic else (-5.0, 5.0), "a": (0.0, 0.05)}
    theta = np.zeros(len(names))
    if names:
        res = minimize(
            lambda th: profile(th)[1] / len(y),
            theta,
            method="L-BFGS-B",
            bounds=[bounds[n] for n in names],
        )
        theta = res.x
    k, sse, z = profile(theta)
    sigma2 = sse / max(1, len(y) - 1 - len(names))
    infl = _inflation(y - k * z)
    se = dict.fromkeys(("b", "a"), 0.0)
    for i, n in enumerate(names):
        eps = max(1e-5, 0.02 * abs(theta[i]))
        up, down = theta.copy(), theta.copy()
        up[i] += eps
        down[i] -= eps
        curv = (profile(up)[1] + profile(down)[1] - 2 * sse) / eps**2
        se[n] = float(np.sqrt(2 * sigma2 / max(curv, 1e-30)) * infl)
    p = dict(zip(names, theta, strict=True))
    se_k = float(np.sqrt(sigma2 / (z @ z)) * infl)
    return _Fit(k, p.get("b", 0.0), p.get("a", 0.0), se_k, se["b"], se["a"], sse, quadratic)


def _inflation(e: np.ndarray, lag: int = 50) -> float:
    """How much autocorrelated residuals inflate a white-noise standard error."""
    n = len(e)
    if n < 4 * lag:
        return 1.0
    e = e - e.mean()
    c0 = float(e @ e)
    s = 1.0
    for k in range(1, lag):
        s += 2 * (1 - k / lag) * float(e[k:] @ e[:-k]) / c0
    return float(np.sqrt(max(1.0, s)))


def _block_cov(X: np.ndarray, e: np.ndarray, sigma2: float) -> np.ndarray:
    inv = np.linalg.inv(X.T @ X)
    return inv * sigma2 * _inflation(e) ** 2


def _heldout_gain(
    folds: list[np.ndarray],
    full: Callable[[np.ndarray], np.ndarray],
    base: Callable[[np.ndarray], np.ndarray],
) -> tuple[float, float]:
    """Held-out residual RMS of the base and the full model (each fitted without the fold)."""
    e_base = []
    e_full = []
    for i, f in enumerate(folds):
        train = np.concatenate([g for j, g in enumerate(folds) if j != i])
        e_base.append(base(train)(f))
        e_full.append(full(train)(f))
    rb = float(np.sqrt(np.mean(np.concatenate(e_base) ** 2)))
    rf = float(np.sqrt(np.mean(np.concatenate(e_full) ** 2)))
    return rb, rf


def _regime(s: Samples, rows: np.ndarray) -> str:
    h = np.nanmedian(s.height_m[rows])
    if np.nanmedian(s.speed_mps[rows]) > 1.0 or np.nanmedian(s.tilt_deg[rows]) > 10.0:
        return "manoeuvre"
    if np.isfinite(h) and h < 1.0:
        return "low hover"
    return "high hover"


@dataclass(frozen=True)
class WeakMotor:
    """The moment-balance verdict on one motor."""

    motor: int
    loss: float
    se: float
    explained: float
    yaw_share: float
    saturated_s: float
    lost_control_s: float | None
    onset_s: float | None
    before: float
    after: float


def _best_motor(v_blocks: np.ndarray, fbar: np.ndarray, G: np.ndarray) -> tuple | None:
    """The single motor whose weakness explains the blocks' mean imbalance best:
    (index, share of the imbalance explained, loss, its standard error, yaw share)."""
    v = v_blocks.mean(axis=0)
    # The scatter from the median absolute deviation: a fast yaw turn's unbalanced moment is
    # split over two neighbouring blocks and cancels in the mean, but would swamp a variance.
    mad = np.median(np.abs(v_blocks - np.median(v_blocks, axis=0)), axis=0)
    se_v = 1.4826 * mad / np.sqrt(len(v_blocks))
    share = fbar.mean(axis=0) / fbar.mean()
    best = None
    for j in range(G.shape[1]):
        g = G[:, j]
        d = float(g @ v / (g @ g))
        r = v - d * g
        explained = 1.0 - float(r @ r) / max(float(v @ v), 1e-30)
        if d > 0 and (best is None or explained > best[1]):
            # d is the loss times motor j's share of the work; the loss is d / share_j.
            se_d = float(np.sqrt(np.sum((g * se_v) ** 2)) / (g @ g))
            yaw_share = float(v[2] * g[2] / (d * g[2] ** 2))
            best = (j, explained, d / share[j], se_d / share[j], yaw_share)
    return best


def _moment_balance(
    s: Samples, vehicle: IdentifiedVehicle, air: np.ndarray
) -> tuple[WeakMotor | None, dict[str, object]]:
    """Which single motor, if any, explains the flight's mean moment imbalance (from the
    moment it started, for a motor that failed during the flight)."""
    F = lagged_square(s.t_s, s.u, vehicle.lag_s)
    G = vehicle.geometry.moment_rows
    n_blocks = max(4, int((s.t_s[air][-1] - s.t_s[air][0]) / BLOCK_S))
    blocks = [b for b in _blocks(s.t_s, air, n_blocks) if len(b) > 10]
    fbar = np.array([F[b].mean(axis=0) for b in blocks])
    # Each block's mean imbalance, in units of one motor's thrust times the arm.
    v_blocks = (fbar @ G.T) / fbar.mean(axis=1, keepdims=True)
    diag = {
        "moment_imbalance": [float(x) for x in v_blocks.mean(axis=0)],
        "command_share": [float(x) for x in fbar.mean(axis=0) / fbar.mean()],
    }
    best = _best_motor(v_blocks, fbar, G)
    if best is None:
        return None, diag
    first = _onset(v_blocks, G[:, best[0]])
    onset = None
    if first is not None:
        onset = _refine_onset(s, F, G, best[0], blocks, first, v_blocks)
        v_blocks, fbar = v_blocks[first:], fbar[first:]
        blocks = blocks[first:]
        best = _best_motor(v_blocks, fbar, G)
        if best is None:
            return None, diag
    j, explained, loss, se, yaw_share = best
    # Held-out: each block's imbalance predicted by motor j fitted on the other blocks.
    g = G[:, j]
    e_before = np.sum(v_blocks**2, axis=1)
    e_after = []
    for i in range(len(v_blocks)):
        rest = np.delete(v_blocks, i, axis=0).mean(axis=0)
        e_after.append(float(np.sum((v_blocks[i] - float(g @ rest / (g @ g)) * g) ** 2)))
    sat = s.u[:, j] >= SATURATED
    dt = float(np.median(np.diff(s.t_s)))
    lost = None
    if np.isfinite(s.attitude_error_deg).any():
        bad = sat & (np.nan_to_num(s.attitude_error_deg) > 30.0)
    else:
        bad = sat & (s.tilt_deg > 60.0)
    if bad.any():
        lost = float(s.t_s[np.argmax(bad)])
    weak = WeakMotor(
        motor=j + 1,
        loss=float(loss),
        se=float(se),
        explained=explained,
        yaw_share=yaw_share,
        saturated_s=float(np.sum(sat[air]) * dt),
        lost_control_s=lost,
        onset_s=onset,
        before=float(np.sqrt(np.mean(e_before))),
        after=float(np.sqrt(np.mean(e_after))),
    )
    return weak, diag


def _refine_onset(
    s: Samples,
    F: np.ndarray,
    G: np.ndarray,
    j: int,
    blocks: list[np.ndarray],
    first: int,
    v_blocks: np.ndarray,
) -> float:
    """The onset time [s] to a quarter second: the first 0.25 s piece of the blocks around the
    step whose imbalance along the motor is past half-way from before to after."""
    g = G[:, j]
    d = v_blocks @ g / (g @ g)
    half = 0.5 * (np.median(d[:first]) + np.median(d[first:]))
    rows = np.concatenate(blocks[max(0, first - 1) : first + 1])
    t = s.t_s[rows]
    for a in np.arange(t[0], t[-1], 0.25):
        piece = rows[(t >= a) & (t < a + 0.25)]
        if len(piece) < 3:
            continue
        f = F[piece].mean(axis=0)
        if float((G @ f) @ g) / f.mean() / (g @ g) > half:
            return float(a)
    return float(s.t_s[blocks[first][0]])


def _onset(v_blocks: np.ndarray, g: np.ndarray) -> int | None:
    """First block of a motor's weakness when its block values step up from a healthy level
    (a motor that failed during the flight).

    Medians and the median absolute deviation, not means: a fast yaw turn splits its
    unbalanced yaw moment over two neighbouring blocks, one high and one low.
    """
    d = v_blocks @ g / (g @ g)
    n = len(d)
    if n < 6:
        return None
    best = None
    for c in range(2, n - 1):
        a, b = np.median(d[:c]), np.median(d[c:])
        mad = np.median(np.abs(np.concatenate([d[:c] - a, d[c:] - b])))
        z = (b - a) / max(1.4826 * mad * np.sqrt(1 / c + 1 / (n - c)), 1e-12)
        if best is None or z > best[0]:
            best = (z, c, a, b)
    z, c, a, b = best
    if z < Z_MIN or a > 0.3 * b:
        return None
    return c


def _finding(
    effect: str,
    params: dict[str, float],
    unc: dict[str, float],
    explanation: str,
    channel: str,
    before: float,
    after: float,
    where: str,
    z: float,
) -> Finding:
    return Finding(
        effect=effect,
        variant="",
        parameters=params,
        uncertainty=unc,
        explanation=explanation,
        fit_before={channel: before},
        fit_after={channel: after},
        channel=channel,
        variable="",
        where=where,
        tests={"robust_z": z, "heldout_rms_before": before, "heldout_rms_after": after},
        indistinguishable_from=[],
        sim_effects=[],
    )


@dataclass
class IdentifiedAnalysis(ForeignAnalysis):
    """:class:`ForeignAnalysis` (import, flight phases, hovers) with the identified vehicle's
    findings."""

    nominal: IdentifiedVehicle | None = None

    def summary(self) -> str:
        """The import's summary, then the nominal model, each finding and the verdict."""
        lines = [f"{self.recording}: {self.airborne_s:.0f} s airborne."]
        if self.phases is not None:
            lines = [x for x in super().summary().splitlines() if not x.startswith("Verdict:")]
        lines += ["", *self.notes]
        if self.mismatches:
            parts = [
                f"{m['t_start']:.0f}-{m['t_end']:.0f} s ({m['regime']}, {100 * m['size']:+.1f} %)"
                for m in self.mismatches[:8]
            ]
            more = len(self.mismatches) - 8
            lines.append(
                "Where thrust per command differs from the nominal model: "
                + "; ".join(parts)
                + (f"; and {more} more windows." if more > 0 else ".")
            )
        for f in self.findings:
            lines += ["", f.explanation]
        lines.append("")
        if self.findings:
            lines.append("Verdict: " + ", ".join(self.verdict) + ".")
        else:
            lines.append("Verdict: nothing significant is missing from the identified model.")
        return "\n".join(lines)


def analyze_identified(
    table: FlightTable,
    reference: FlightTable | None = None,
    progress: Callable[[str, int, int], object] | None = None,
    report_dir: str | os.PathLike[str] | None = None,
) -> IdentifiedAnalysis:
    """Identify the vehicle, locate where the flight departs from it and name the physics.

    Parameters
    ----------
    table : FlightTable
        The imported flight.
    reference : FlightTable, optional
        A flight of the same vehicle to identify the nominal model from (else this flight's
        own training blocks); a mass change is only tested against one.
    progress : callable, optional
        ``progress(stage, done, total)``.
    report_dir : str or path, optional
        Where to write the thrust-ratio plot.

    Returns
    -------
    IdentifiedAnalysis
        Findings with ``parameters.motor`` in the log's numbering; windows and times in the
        imported time base.
    """
    total = 5

    def step(stage: str, done: int) -> None:
        if progress:
            progress(stage, done, total)

    s = samples_of(table)
    warnings = [*table.warnings, *s.warnings]
    M = s.u.shape[1]
    geometry = geometry_of(table, M) if M > 1 else None
    if geometry is None and M > 1:
        warnings.append(
            f"the log does not say where its {M} motors are ({table.vehicle.frame or 'frame'}"
            " unknown): the weak-motor test is not run"
        )
    elif geometry is not None and geometry.source.startswith("assumed"):
        warnings.append(f"motor positions {geometry.source}")
    air = np.flatnonzero(s.airborne)
    ref_vehicle = None
    if reference is not None:
        rs = samples_of(reference)
        ref_vehicle = identify(
            rs, geometry_of(reference, M), f"the reference flight {Path(reference.path).name}"
        )
    vehicle = identify(s, geometry, "this flight (its training blocks)")
    step("identified", 1)
    findings: list[Finding] = []
    diagnostics: dict[str, object] = {"nominal": vehicle.describe()}
    dt = float(np.median(np.diff(s.t_s)))
    t = s.t_s
    weights = np.ones((len(t), M))

    # Weak or failing motor.
    if geometry is not None:
        weak, diag = _moment_balance(s, vehicle, air)
        diagnostics["motors"] = diag
        if weak is not None:
            material = weak.loss >= MATERIAL["weak_motor"]
            significant = weak.loss / max(weak.se, 1e-12) >= Z_MIN
            consistent = weak.explained >= 0.6 and weak.yaw_share >= 0.4
            diag["candidate"] = {
                "motor": weak.motor,
                "loss": weak.loss,
                "se": weak.se,
                "explained": weak.explained,
                "yaw_share": weak.yaw_share,
            }
            if material and significant and consistent and weak.after < weak.before:
                weak_rows = t >= (weak.onset_s or -np.inf)
                weights[weak_rows, weak.motor - 1] = 1.0 - weak.loss
                params = {"motor": float(weak.motor), "loss": weak.loss}
                text = (
                    f"Weak motor: motor {weak.motor} (the log's numbering) makes about "
                    f"{100 * weak.loss:.0f} % less thrust than its command asks for "
                    f"(+- {100 * weak.se:.0f} %), so the controller keeps it working harder "
                    f"than its share to hold the vehicle level; the imbalance is along that "
                    "motor's arm and of its spin direction, which a misplaced centre of mass "
                    "or a yaw trim would not give."
                )
                if weak.onset_s is not None:
                    params["_onset_s"] = weak.onset_s
                    text += f" It became weak at about {weak.onset_s:.0f} s."
                if weak.saturated_s > 0:
                    params["_saturated_s"] = weak.saturated_s
                    text += f" It ran at full command for {weak.saturated_s:.1f} s."
                if weak.lost_control_s is not None:
                    params["_lost_control_s"] = weak.lost_control_s
                    text += (
                        f" At {weak.lost_control_s:.1f} s it was saturated and the attitude "
                        "ran away from its setpoint: control was lost there."
                    )
                findings.append(
                    _finding(
                        "weak_motor",
                        params,
                        {"loss": weak.se},
                        text,
                        "moment balance",
                        weak.before,
                        weak.after,
                        "over the whole flight",
                        weak.loss / max(weak.se, 1e-12),
                    )
                )
    step("motors", 2)

    # Vertical channel: thrust per command.
    F = lagged_square(t, s.u, vehicle.lag_s) * weights
    S_all = F.sum(axis=1)
    rows = air
    y = s.thrust_mps2[rows]
    S = S_all[rows]
    if s.voltage_v is not None:
        v0 = vehicle.start_voltage_v or float(np.median(s.voltage_v[rows][:50]))
        x_sag_all = (s.voltage_v / v0) ** 2 - 1.0
        quadratic = False
        sag_words = "as the battery voltage fell"
    else:
        drawn = np.cumsum(np.where(s.airborne, S_all, 0.0)) * dt
        x_sag_all = drawn / max(drawn[-1], 1e-9)
        quadratic = True
        sag_words = "as the flight went on (energy drawn; the log has no voltage)"
    x_sag = x_sag_all[rows]
    h_all = s.height_m
    has_h = np.isfinite(h_all[rows]).all() and np.nanmin(h_all[rows]) < 1.5
    h = h_all[rows] if has_h else None
    folds = _folds(t[rows], FOLDS)
    # Where ground effect is judged: the low end of the airborne heights, not the last
    # centimetres of a landing.
    low_h = float(np.nanpercentile(h, 5)) if h is not None else float("nan")

    def predictor(use_sag: bool, use_ge: bool) -> Callable[[np.ndarray], Callable]:
        def fit_on(train: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
            f = _vertical_fit(
                y[train],
                S[train],
                x_sag[train] if use_sag else None,
                h[train] if use_ge else None,
                quadratic,
            )

            def resid(test: np.ndarray) -> np.ndarray:
                xs = x_sag[test] if use_sag else None
                return y[test] - f.k * S[test] * f.factor(xs, h[test] if use_ge else None)

            return resid

        return fit_on

    chosen = {"sag": False, "ge": False}
    nominal_fit = _vertical_fit(y, S, None, None, quadratic)
    for _ in range(2):
        best = None
        for name in ("sag", "ge"):
            if chosen[name] or (name == "ge" and h is None):
                continue
            trial = dict(chosen, **{name: True})
            rb, rf = _heldout_gain(
                folds,
                predictor(trial["sag"], trial["ge"]),
                predictor(chosen["sag"], chosen["ge"]),
            )
            f = _vertical_fit(
                y, S, x_sag if trial["sag"] else None, h if trial["ge"] else None, quadratic
            )
            if name == "sag":
                end = float(np.median(x_sag[-max(10, len(x_sag) // 50) :]))
                size = float(1.0 - _sag_factor(np.array([end]), f.b, quadratic)[0])
                z = f.b / max(f.se_b, 1e-12)
                ok = size >= MATERIAL["battery_sag"] and z >= Z_MIN
            else:
                size = float(_ge_factor(np.array([low_h]), f.a)[0] - 1.0)
                z = f.a / max(f.se_a, 1e-12)
                ok = size >= MATERIAL["ground_effect"] and z >= Z_MIN
            if ok and rf < rb and (best is None or rb - rf > best[1]):
                best = (name, rb - rf, f, rb, rf, z, size)
        if best is None:
            break
        chosen[best[0]] = True
        name, _, f, rb, rf, z, size = best
        if name == "sag":
            findings.append(
                _finding(
                    "battery_sag",
                    {"thrust_loss_at_end": size},
                    {"thrust_loss_at_end": abs(size) * f.se_b / max(abs(f.b), 1e-12)},
                    f"Battery sag: the same motor command made less and less thrust {sag_words};"
                    f" by the end of the flight about {100 * size:.1f} % less, so the motors "
                    "needed more command for the same lift.",
                    "thrust",
                    rb,
                    rf,
                    "growing towards the end of the flight",
                    z,
                )
            )
        else:
            low = low_h
            findings.append(
                _finding(
                    "ground_effect",
                    {"a_m2": f.a, "_thrust_gain_at_lowest": size, "_lowest_height_m": low},
                    {"a_m2": f.se_a},
                    "Ground effect: near the floor the rotors push against their own "
                    f"downwash, so the same command lifts more: {100 * size:.1f} % more thrust "
                    f"at {low:.2f} m, fading with the square of the height "
                    f"(1 / (1 - a / h^2), a = {f.a:.3g} m^2).",
                    "thrust",
                    rb,
                    rf,
                    f"below about {2 * np.sqrt(f.a / 0.02):.1f} m",
                    z,
                )
            )
    final = _vertical_fit(
        y, S, x_sag if chosen["sag"] else None, h if chosen["ge"] else None, quadratic
    )
    step("thrust", 3)

    # Mass change against the reference flight.
    if ref_vehicle is not None:
        k_ref = ref_vehicle.thrust_gain_mps2
        ratio = k_ref / final.k
        se = ratio * np.hypot(final.se_k / final.k, ref_vehicle.thrust_gain_se / k_ref)
        change = ratio - 1.0
        z = abs(change) / max(se, 1e-12)
        diagnostics["mass_ratio"] = {"ratio": ratio, "se": se}
        if abs(change) >= MATERIAL["mass_change"] and z >= Z_MIN:
            params = {"mass_change": change}
            text = (
                f"Mass change: the same lift took {100 * abs(ratio - 1):.0f} % "
                f"{'more' if change > 0 else 'less'} motor command (sum of command squared) "
                "at take-off than on the reference flight, so the vehicle is about "
                f"{100 * abs(change):.0f} % "
                f"{'heavier (a payload, a bigger battery)' if change > 0 else 'lighter'}."
            )
            if table.vehicle.mass_kg:
                params["_mass_change_kg"] = change * table.vehicle.mass_kg
                text += f" That is {change * table.vehicle.mass_kg:+.2f} kg."
            if s.voltage_v is None:
                text += (
                    " Neither log has the battery voltage, so a battery less charged at "
                    "take-off than on the reference day would look the same."
                )
            found = _finding(
                "mass_change",
                params,
                {"mass_change": se},
                text,
                "thrust",
                float(np.sqrt(np.mean((y - k_ref * S) ** 2))),
                float(np.sqrt(np.mean((y - final.k * S) ** 2))),
                "over the whole flight",
                z,
            )
            if s.voltage_v is None:
                found.indistinguishable_from.append("battery_sag")
            findings.append(found)

    # Drag in forward flight.
    if s.horizontal_mps2 is not None and s.v_body_mps is not None:
        ok = s.airborne & np.isfinite(s.horizontal_mps2).all(axis=1)
        r2 = np.flatnonzero(ok)
        fx = s.horizontal_mps2[r2].reshape(-1)
        vx = s.v_body_mps[r2].reshape(-1)
        if np.percentile(np.abs(vx), 95) <= 1.0:
            warnings.append(
                "the flight has hardly any forward flight (95 % of the time below 1 m/s): "
                "drag is not tested"
            )
        else:
            X = np.column_stack([-vx, np.tile([1.0, 0.0], len(r2)), np.tile([0.0, 1.0], len(r2))])
            beta, *_ = np.linalg.lstsq(X, fx, rcond=None)
            e = fx - X @ beta
            cov = _block_cov(X, e, float(e @ e) / (len(e) - 3))
            d, se_d = float(beta[0]), float(np.sqrt(cov[0, 0]))
            dfolds = [r2[f] for f in _folds(t[r2], FOLDS)]
            eb, ef = [], []
            for i, f in enumerate(dfolds):
                tr = np.concatenate([g for j, g in enumerate(dfolds) if j != i])
                ytr = s.horizontal_mps2[tr]
                yte = s.horizontal_mps2[f]
                eb.append((yte - ytr.mean(axis=0)).reshape(-1))
                Xtr = np.column_stack(
                    [
                        -s.v_body_mps[tr].reshape(-1),
                        np.tile([1.0, 0.0], len(tr)),
                        np.tile([0.0, 1.0], len(tr)),
                    ]
                )
                bt, *_ = np.linalg.lstsq(Xtr, ytr.reshape(-1), rcond=None)
                pred = -bt[0] * s.v_body_mps[f] + bt[1:]
                ef.append((yte - pred).reshape(-1))
            rb = float(np.sqrt(np.mean(np.concatenate(eb) ** 2)))
            rf = float(np.sqrt(np.mean(np.concatenate(ef) ** 2)))
            z = d / max(se_d, 1e-12)
            diagnostics["drag"] = {"d_per_s": d, "se": se_d}
            if d >= MATERIAL["drag"] and z >= Z_MIN and rf < rb:
                findings.append(
                    _finding(
                        "drag",
                        {"d_per_s": d},
                        {"d_per_s": se_d},
                        f"Drag in forward flight: the rotors and body are pushed back in "
                        f"proportion to the airspeed, {d:.2f} m/s^2 per m/s; the vehicle needs "
                        f"more tilt to hold a speed than a drag-free model says "
                        f"({d * 5 / G_MPS2 * 57.3:.0f} deg more at 5 m/s).",
                        "horizontal specific force",
                        rb,
                        rf,
                        "in forward flight",
                        z,
                    )
                )
    step("drag", 4)

    notes = _fact_notes(table, s, diagnostics, any(f.effect == "weak_motor" for f in findings))
    mismatches = _mismatches(s, rows, y, nominal_fit, S)
    airborne_s = float(len(air) * dt)
    result = IdentifiedAnalysis(
        recording=Path(table.path).name,
        mismatches=mismatches,
        findings=findings,
        unexplained=[],
        diagnostics=diagnostics,
        candidates=[],
        duration_s=float(t[-1] - t[0]),
        airborne_s=airborne_s,
        notes=[
            vehicle.describe(),
            *([ref_vehicle.describe()] if ref_vehicle is not None else []),
            "mass change is only tested against a reference flight (--reference)"
            if ref_vehicle is None
            else "",
            *notes,
        ],
        read_warnings=warnings,
        table=table,
        nominal=vehicle,
    )
    result.notes = [n for n in result.notes if n]
    if report_dir is not None:
        result.report_files = _plot(Path(report_dir), s, rows, y, nominal_fit, final, S)
    step("report", 5)
    return result


def _fact_notes(
    table: FlightTable, s: Samples, diagnostics: dict[str, object], weak_found: bool
) -> list[str]:
    """Plain facts the identification shows beside the findings: how the motors share the
    work, and how the stack's own thrust command compares with the thrust the motion shows."""
    out = []
    air = s.airborne
    share = s.u[air].mean(axis=0) / s.u[air].mean()
    if len(share) > 1:
        lo, hi = int(np.argmin(share)), int(np.argmax(share))
        text = (
            "Motor command shares (each motor's mean command over the mean of all, the log's "
            "numbering): "
            + ", ".join(f"{i + 1}: {x:.3f}" for i, x in enumerate(share))
            + f"; motor {hi + 1} works hardest ({100 * (share[hi] - 1):+.1f} %), motor "
            f"{lo + 1} least ({100 * (share[lo] - 1):+.1f} %)."
        )
        cand = diagnostics.get("motors", {}).get("candidate")
        if cand and not weak_found:
            z = cand["loss"] / max(cand["se"], 1e-12)
            text += (
                f" As one weak motor this would be motor {cand['motor']} with "
                f"{100 * cand['loss']:.0f} +- {100 * cand['se']:.0f} % less thrust (z = {z:.1f}), "
                f"which explains {100 * cand['explained']:.0f} % of the moment imbalance: "
            )
            text += (
                "not called a fault (an accepted weak motor needs z >= 5, a loss of at least "
                f"{100 * MATERIAL['weak_motor']:.0f} % and the imbalance along that motor's arm "
                "and spin)."
            )
        out.append(text)
    if "thrust_cmd_n" in table and table.vehicle.mass_kg:
        cmd = np.interp(s.t_s, table["thrust_cmd_n"].t_s, table["thrust_cmd_n"].values)
        measured = table.vehicle.mass_kg * s.thrust_mps2[air]
        ratio = float(np.median(cmd[air]) / np.median(measured))
        out.append(
            f"The stack's own thrust command is {ratio:.2f} times the thrust its motion shows "
            f"(median {np.median(cmd[air]):.2f} N against {np.median(measured):.2f} N for "
            f"{table.vehicle.mass_kg:g} kg): its thrust model is off by that factor."
        )
    return out


def _mismatches(
    s: Samples, rows: np.ndarray, y: np.ndarray, fit: _Fit, S: np.ndarray
) -> list[dict[str, object]]:
    """2 s windows where the thrust per command differs from the nominal model."""
    out = []
    ratio = y / np.maximum(fit.k * S, 1e-9) - 1.0
    t = s.t_s[rows]
    edges = np.arange(t[0], t[-1], BLOCK_S)
    noise = float(np.std(ratio)) or 1.0
    for a in edges:
        m = (t >= a) & (t < a + BLOCK_S)
        if m.sum() < 20:
            continue
        value = float(np.mean(ratio[m]))
        se = noise / np.sqrt(m.sum()) * 5.0
        if abs(value) > 0.015 and abs(value) > 3 * se:
            out.append(
                {
                    "channel": "thrust",
                    "t_start": float(a),
                    "t_end": float(a + BLOCK_S),
                    "regime": _regime(s, rows[m]),
                    "size": value,
                    "unit": "fraction of thrust per command",
                }
            )
    return out


def _plot(
    out_dir: Path,
    s: Samples,
    rows: np.ndarray,
    y: np.ndarray,
    nominal: _Fit,
    final: _Fit,
    S: np.ndarray,
) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(9, 3.5))
    t = s.t_s[rows]
    ratio = y / np.maximum(nominal.k * S, 1e-9)
    k = max(1, len(t) // 2000)
    ax.plot(t[::k], ratio[::k], ".", ms=2, label="measured / nominal")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("thrust per command [-]")
    ax.legend()
    fig.tight_layout()
    path = out_dir / "thrust_ratio.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return [str(path)]


def analyze_imported(
    path: str | os.PathLike[str],
    reference: str | os.PathLike[str] | None = None,
    report_dir: str | os.PathLike[str] | None = None,
    progress: Callable[[str, int, int], object] | None = None,
) -> ForeignAnalysis:
    """Import a log of another flight stack, locate its flight, identify the vehicle and name
    what its model left out.

    Parameters
    ----------
    path : str or path
        The log (any format the importers read, plain or gzip).
    reference : str or path, optional
        A log of a flight of the same vehicle to identify the nominal model from.
    report_dir : str or path, optional
        Where to write the plots.
    progress : callable, optional
        ``progress(stage, done, total)``.

    Returns
    -------
    ForeignAnalysis
        An :class:`IdentifiedAnalysis` when the vehicle could be identified; else the import
        and its located flight, with the reason in the warnings.

    Raises
    ------
    quadgs.importers.errors.LogImportError
        One line naming the file and what is wrong.
    """
    base = analyze_foreign(path, report_dir, progress)
    ref_table = None
    if reference is not None:
        from quadgs.importers.detect import import_log

        ref_table = import_log(reference)
    try:
        found = analyze_identified(base.table, ref_table, progress, report_dir)
    except AnalysisError as exc:
        base.read_warnings.append(f"the vehicle could not be identified: {exc}")
        return base
    warnings = [w for w in base.read_warnings if w != NO_MODEL]
    warnings += [w for w in found.read_warnings if w not in warnings]
    return IdentifiedAnalysis(
        recording=base.recording,
        mismatches=found.mismatches,
        findings=found.findings,
        unexplained=[],
        diagnostics={**base.diagnostics, "identified": found.diagnostics},
        candidates=[],
        duration_s=base.duration_s,
        airborne_s=found.airborne_s,
        notes=found.notes,
        read_warnings=warnings,
        report_files=[*base.report_files, *found.report_files],
        table=base.table,
        phases=base.phases,
        hover=base.hover,
        nominal=found.nominal,
    )
