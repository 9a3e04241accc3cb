"""The dashboard's streaming plots, declared as data (:class:`PlotSpec`) and drawn by uPlot.

A plot is a title, a y label and series, each series one column of the telemetry window
(``Station.window`` or ``Replay.window``) times a scale. :data:`LIVE_PLOTS` is the Plots
tab in order; :data:`OVERLAY_PLOT` is shown only while a replay carries an estimator overlay.
Adding a plot is one more :class:`PlotSpec` here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Most points per plotted series; longer windows are thinned.
MAX_POINTS = 500
_DEG_PER_RAD = 180 / math.pi

COLOURS = {
    "est": "#1f77b4",
    "ref": "#ff7f0e",
    "truth": "#2ca02c",
    "pwm": ("#1f77b4", "#d62728", "#2ca02c", "#9467bd"),
    "rx": "#1f77b4",
    "tx": "#d62728",
    "overlay": ("#9467bd", "#8c564b"),
}


@dataclass(frozen=True)
class SeriesSpec:
    """One line of a plot: ``column * scale`` from the telemetry window.

    ``truth_only`` series exist only when the vehicle is simulated (its ground truth).
    """

    label: str
    colour: str
    column: str
    scale: float = 1.0
    truth_only: bool = False


@dataclass(frozen=True)
class PlotSpec:
    """One uPlot chart: title, y axis label (the unit) and its series."""

    title: str
    y_label: str
    series: tuple[SeriesSpec, ...]
    visible: bool = True

    def shown_series(self, truth: bool) -> tuple[SeriesSpec, ...]:
        """The series drawn when ground truth is (or is not) available."""
        return tuple(s for s in self.series if truth or not s.truth_only)


def _attitude(title: str, column: str) -> PlotSpec:
    return PlotSpec(
        title,
        "deg",
        (
            SeriesSpec("estimate", COLOURS["est"], column, _DEG_PER_RAD),
            SeriesSpec("setpoint", COLOURS["ref"], f"{column}_ref", _DEG_PER_RAD),
            SeriesSpec("truth", COLOURS["truth"], f"true_{column}", _DEG_PER_RAD, True),
        ),
    )


LIVE_PLOTS: tuple[PlotSpec, ...] = (
    _attitude("Roll", "phi"),
    _attitude("Pitch", "theta"),
    PlotSpec(
        "Height",
        "m",
        (
            SeriesSpec("z", COLOURS["est"], "z"),
            SeriesSpec("reference", COLOURS["ref"], "z_ref"),
            SeriesSpec("truth", COLOURS["truth"], "true_h", truth_only=True),
        ),
    ),
    PlotSpec(
        "Climb rate (-w)",
        "m/s",
        (
            SeriesSpec("estimate", COLOURS["est"], "w", -1.0),
            SeriesSpec("truth", COLOURS["truth"], "true_w", -1.0, True),
        ),
    ),
    PlotSpec(
        "Motors",
        "us",
        tuple(SeriesSpec(f"pwm{i}", c, f"pwm{i}") for i, c in enumerate(COLOURS["pwm"], 1)),
    ),
    PlotSpec(
        "Link",
        "B/s",
        (
            SeriesSpec("received", COLOURS["rx"], "link_rx_Bps"),
            SeriesSpec("sent", COLOURS["tx"], "link_tx_Bps"),
        ),
    ),
)

OVERLAY_PLOT = PlotSpec(
    "Estimator overlay (replay)",
    "deg",
    (
        SeriesSpec("firmware roll", COLOURS["est"], "phi", _DEG_PER_RAD),
        SeriesSpec("overlay roll", COLOURS["overlay"][0], "overlay_phi", _DEG_PER_RAD),
        SeriesSpec("firmware pitch", COLOURS["ref"], "theta", _DEG_PER_RAD),
        SeriesSpec("overlay pitch", COLOURS["overlay"][1], "overlay_theta", _DEG_PER_RAD),
    ),
    visible=False,
)


def thin(n: int) -> slice:
    """Every k-th of ``n`` samples, ending at the newest, so at most :data:`MAX_POINTS`."""
    step = max(1, math.ceil(n / MAX_POINTS))
    return slice((n - 1) % step, n, step)


def fill_gaps(values: np.ndarray) -> np.ndarray:
    """NaN -> the previous finite value (0 before any): uPlot's autoscale dislikes NaN."""
    out = np.asarray(values, dtype=float).copy()
    bad = ~np.isfinite(out)
    if not bad.any():
        return out
    idx = np.where(~bad, np.arange(len(out)), 0)
    np.maximum.accumulate(idx, out=idx)
    out = out[idx]
    out[~np.isfinite(out)] = 0.0
    return out


def series_values(columns: dict[str, np.ndarray], series: SeriesSpec) -> np.ndarray:
    """``series``' values in a window of columns; NaN throughout when the column is absent."""
    values = columns.get(series.column)
    if values is None:
        length = len(next(iter(columns.values()))) if columns else 0
        return np.full(length, np.nan)
    return values * series.scale


class Plot:
    """One uPlot chart of a tab, built from its :class:`PlotSpec`.

    Parameters
    ----------
    gui : viser GUI API
        The tab's ``client.gui``.
    spec : PlotSpec
        What to draw.
    truth : bool
        The vehicle is simulated: draw the ``truth_only`` series too.
    """

    def __init__(self, gui, spec: PlotSpec, truth: bool) -> None:
        self.spec = spec
        self.series = spec.shown_series(truth)
        empty = tuple(np.zeros(2) for _ in range(len(self.series) + 1))
        self.handle = gui.add_uplot(
            data=empty,
            series=(
                {"label": "t [s]"},
                *({"label": s.label, "stroke": s.colour, "width": 1.5} for s in self.series),
            ),
            title=spec.title,
            scales={"x": {"time": False}},
            axes=({"label": "t [s]"}, {"label": spec.y_label, "size": 52}),
            legend={"show": True, "live": False},
            cursor={"show": False},
            aspect=2.8,
            visible=spec.visible,
        )

    def push(self, x: np.ndarray, columns: dict[str, np.ndarray]) -> None:
        """Draw the window ``columns`` against ``x`` [s] (thinned; nothing when all NaN)."""
        if len(x) < 2 or not self.handle.visible:
            return
        sl = thin(len(x))
        raw = [series_values(columns, s)[sl] for s in self.series]
        if not any(np.isfinite(y).any() for y in raw):
            return  # nothing to show (a basic-profile link has no attitude): no fake zeros
        ys = tuple(fill_gaps(y) for y in raw)
        self.handle.data = (np.asarray(x[sl], dtype=float), *ys)
