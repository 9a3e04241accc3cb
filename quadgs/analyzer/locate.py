"""Where the recording and the model differ: windows, conditioning variables, residual tests.

The level-form residual of each channel is cut into 1 s windows; a low-order polynomial per
window gives a local residual in physical units (the height's curvature is an unexplained
vertical acceleration, a gyro's slope an unexplained angular acceleration, the
accelerometer's and compass's mean an offset) with its standard error from the window's own
scatter. Those window values are what the mismatch list, the conditioning-variable tests and
the catch-all use.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy import stats

from quadgs.analyzer.fit import project
from quadgs.analyzer.flight import Flight
from quadgs.analyzer.model import Basis, Channel

WINDOW_S = 1.0
#: Polynomial degree per channel and the derivative taken (value, 1st or 2nd).
#: The identified vehicle's channels (``thrust``, ``fx``, ``fy``:
#: :mod:`quadgs.analyzer.identified_basis`) by each window's mean residual.
WINDOW_MODEL = {
    "z": 2,
    "p": 1,
    "q": 1,
    "r": 1,
    "az": 0,
    "ax": 0,
    "ay": 0,
    "heading": 0,
    "thrust": 0,
    "fx": 0,
    "fy": 0,
}
WINDOW_UNITS = {
    "z": "m/s^2",
    "p": "rad/s^2",
    "q": "rad/s^2",
    "r": "rad/s^2",
    "az": "m/s^2",
    "ax": "m/s^2",
    "ay": "m/s^2",
    "heading": "deg",
    "thrust": "m/s^2",
    "fx": "m/s^2",
    "fy": "m/s^2",
}
#: What a window value of each channel means.
WINDOW_MEANING = {
    "z": "vertical acceleration",
    "p": "roll acceleration",
    "q": "pitch acceleration",
    "r": "yaw acceleration",
    "az": "z accelerometer offset",
    "ax": "x accelerometer offset",
    "ay": "y accelerometer offset",
    "heading": "heading error",
    "thrust": "specific thrust",
    "fx": "forward specific force",
    "fy": "rightward specific force",
}
#: Smallest window value [channel units] worth calling a mismatch or unexplained structure.
MATERIAL = {
    "z": 0.06,
    "p": 0.4,
    "q": 0.4,
    "r": 0.15,
    "az": 0.25,
    "ax": 0.25,
    "ay": 0.25,
    "heading": 1.5,
    "thrust": 0.15,
    "fx": 0.25,
    "fy": 0.25,
}
CONDITIONING = (
    "height",
    "time",
    "energy",
    "velocity",
    "throttle",
    "throttle rate",
    "tilt",
    "heading",
)
VARIABLE_UNITS = {
    "height": "m",
    "time": "s",
    "energy": "hover-s",
    "velocity": "m/s",
    "throttle": "us",
    "throttle rate": "us/s",
    "tilt": "deg",
    "heading": "deg",
    "speed": "m/s",
    "command": "0-1",
}


def conditioning_variables(basis: Basis) -> dict[str, np.ndarray]:
    """Per-row conditioning variables (all from data up to the row)."""
    f = basis.flight
    col = f.col
    throttle = f.pwm_us.mean(axis=1)
    rate = np.concatenate([[0.0], np.diff(throttle) / np.diff(f.t_s)])
    rate = np.convolve(rate, np.ones(10) / 10, mode="full")[: len(rate)]
    omega0 = basis.params.hover_omega_radps
    load = np.mean((basis.nominal.omega_radps / omega0) ** 3, axis=1)
    energy = np.concatenate([[0.0], np.cumsum(load[:-1]) * 1e-3])[basis.tick]
    return {
        "height": col["z"] * np.cos(col["phi"]) * np.cos(col["theta"]),
        "time": f.t_s,
        "energy": energy,
        "velocity": -col["w"],
        "throttle": throttle,
        "throttle rate": rate,
        "tilt": np.degrees(np.hypot(col["phi"], col["theta"])),
        "heading": (col["heading"] + 180.0) % 360.0 - 180.0,
    }


@dataclass
class Windows:
    """Window values of one channel's residual."""

    channel: str
    t_start: np.ndarray
    t_end: np.ndarray
    value: np.ndarray
    se: np.ndarray
    rows: list[np.ndarray]


def window_values(ch: Channel, resid: np.ndarray) -> Windows:
    """1 s window estimates of a channel's residual (already in channel units)."""
    degree = WINDOW_MODEL[ch.name]
    e = project(ch, resid)
    t = ch.t_s
    gap = np.concatenate([[True], np.diff(t) > 0.05])
    if ch.order >= 0:
        gap |= np.concatenate([[True], np.diff(ch.seg) != 0])
    starts = [*np.flatnonzero(gap).tolist(), len(t)]
    t0s, t1s, vals, ses, rows = [], [], [], [], []
    for a, b in itertools.pairwise(starts):
        span = t[b - 1] - t[a]
        pieces = max(1, round(span / WINDOW_S))
        edges = t[a] + span * np.arange(pieces + 1) / pieces
        piece = np.clip(np.searchsorted(edges, t[a:b], side="right") - 1, 0, pieces - 1)
        for k in range(pieces):
            idx = np.flatnonzero(piece == k) + a
            if len(idx) < degree + 6:
                continue
            tau = t[idx] - t[idx].mean()
            w = ch.w[idx] / np.median(ch.w[idx])
            V = np.vander(tau, degree + 1, increasing=True) * w[:, None]
            coef, *_ = np.linalg.lstsq(V, e[idx] * w, rcond=None)
            res = e[idx] * w - V @ coef
            dof = max(len(idx) - degree - 1, 1)
            s2 = float(res @ res) / dof
            cov = s2 * np.linalg.pinv(V.T @ V)
            factor = 2.0 if degree == 2 else 1.0
            j = degree if degree <= 2 else 0
            j = 2 if degree == 2 else (1 if degree == 1 else 0)
            vals.append(factor * coef[j])
            ses.append(factor * np.sqrt(cov[j, j]))
            t0s.append(t[idx[0]])
            t1s.append(t[idx[-1]])
            rows.append(ch.rows[idx])
    return Windows(ch.name, np.array(t0s), np.array(t1s), np.array(vals), np.array(ses), rows)


def dependence(
    win: Windows, variables: dict[str, np.ndarray], bins: int = 8
) -> dict[str, dict[str, float]]:
    """Weighted one-way test of the window values against each conditioning variable.

    Returns, per variable: ``chi2`` (between-bin chi-square, ``bins - 1`` dof), ``p`` and
    ``spread`` (largest |bin mean| minus the weighted grand mean, channel units).
    """
    out: dict[str, dict[str, float]] = {}
    if len(win.value) < 3 * bins:
        return out
    w = 1.0 / np.maximum(win.se, 1e-12) ** 2
    for name, v in variables.items():
        x = np.array([np.mean(v[r]) for r in win.rows])
        edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
        if len(edges) < 3:
            continue
        b = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
        sw = np.bincount(b, w, len(edges) - 1)
        ok = sw > 0
        means = np.bincount(b, w * win.value, len(edges) - 1)[ok] / sw[ok]
        grand = float(np.sum(w * win.value) / np.sum(w))
        chi2 = float(np.sum(sw[ok] * (means - grand) ** 2))
        dof = max(int(ok.sum()) - 1, 1)
        out[name] = {
            "chi2": chi2,
            "dof": float(dof),
            "p": float(stats.chi2.sf(chi2, dof)),
            "spread": float(np.max(np.abs(means - grand))),
        }
    return out


def binned(
    win: Windows, variable: np.ndarray, bins: int = 10
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bin centres, weighted means and their standard errors of window values."""
    x = np.array([np.mean(variable[r]) for r in win.rows])
    if len(x) == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    if len(edges) < 2:
        edges = np.array([x.min() - 1e-9, x.max() + 1e-9])
    b = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    w = 1.0 / np.maximum(win.se, 1e-12) ** 2
    n = len(edges) - 1
    sw = np.bincount(b, w, n)
    ok = sw > 0
    mean = np.bincount(b, w * win.value, n)[ok] / sw[ok]
    centre = np.bincount(b, x, n)[ok] / np.bincount(b, None, n)[ok]
    return centre, mean, 1.0 / np.sqrt(sw[ok])


def ljung_box(e: np.ndarray, lags: int = 20) -> float:
    """Ljung-Box p-value of whiteness for a residual series."""
    e = e - e.mean()
    n = len(e)
    if n < 5 * lags:
        return float("nan")
    denom = float(e @ e)
    q = 0.0
    for k in range(1, lags + 1):
        rho = float(e[k:] @ e[:-k]) / denom
        q += rho * rho / (n - k)
    return float(stats.chi2.sf(n * (n + 2) * q, lags))


def cross_correlation(e: np.ndarray, u: np.ndarray, max_lag: int = 25) -> tuple[float, int, float]:
    """Largest |normalised cross-correlation| of e with u over lags -max..max, its lag
    (positive: u leads) and the 99 % bound."""
    e = (e - e.mean()) / (e.std() or 1.0)
    u = (u - u.mean()) / (u.std() or 1.0)
    n = len(e)
    best, best_lag = 0.0, 0
    for lag in range(-max_lag, max_lag + 1):
        c = float(e[lag:] @ u[: n - lag]) / n if lag >= 0 else float(e[:lag] @ u[-lag:]) / n
        if abs(c) > abs(best):
            best, best_lag = c, lag
    return best, best_lag, 2.576 / np.sqrt(n)


def mismatch_windows(flight: Flight, win: Windows, z_min: float = 4.5) -> list[dict[str, object]]:
    """Merged runs of windows whose value is significant and material."""
    sig = (np.abs(win.value) > z_min * win.se) & (np.abs(win.value) > MATERIAL[win.channel])
    out: list[dict[str, object]] = []
    k = 0
    while k < len(sig):
        if not sig[k]:
            k += 1
            continue
        j = k
        while j + 1 < len(sig) and sig[j + 1] and win.t_start[j + 1] - win.t_end[j] < 0.2:
            j += 1
        rows = np.concatenate(win.rows[k : j + 1])
        mask = np.zeros(flight.n, bool)
        mask[rows] = True
        out.append(
            {
                "channel": win.channel,
                "t_start": round(float(win.t_start[k]), 2),
                "t_end": round(float(win.t_end[j]), 2),
                "regime": flight.regime_name(mask),
                "size": float(np.sqrt(np.mean(win.value[k : j + 1] ** 2))),
                "unit": WINDOW_UNITS[win.channel],
                "meaning": WINDOW_MEANING[win.channel],
            }
        )
        k = j + 1
    return out
