"""Figures 8.5, 9.3, 9.4, 9.8 and 10.5 regenerated as PNG, each with the thesis's caption."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadgs.reproduce import thesis_values as tv
from quadgs.reproduce.estimators import ESTIMATORS
from quadgs.reproduce.results import Reproduction

#: Figure file names, in the order they are written.
FIGURES = ("fig_8_5", "fig_9_3", "fig_9_4", "fig_9_8", "fig_10_5")


def _caption(fig: Figure, key: str, note: str) -> None:
    body = "\n".join(textwrap.wrap(note, 110))
    fig.text(0.5, 0.01, f"{tv.CAPTIONS[key]}\n{body}", ha="center", va="bottom", fontsize=7)


def _fig_8_5(rep: Reproduction) -> Figure:
    flight = rep.flight
    fig = Figure(figsize=(7, 9))
    axes = fig.subplots(4, 1)
    panels = (
        ("X", 6, 1.0, "X (m)", (16, 26)),
        ("Y", 7, 1.0, "Y (m)", (26, 36)),
        ("Z", 8, -1.0, "Z (m) (height)", (0, 10)),
        ("psi", 11, 1.0, "psi (deg)", (6, 16)),
    )
    for ax, (name, index, sign, label, window) in zip(axes, panels, strict=True):
        scale = np.degrees(1.0) if name == "psi" else 1.0
        ax.plot(flight.t_s, sign * flight.state[:, index] * scale, label="Response")
        ax.plot(flight.t_s, sign * flight.reference[:, index] * scale, "--", label="Reference")
        ax.set_xlim(*window)
        ax.set_ylabel(label)
        ax.set_title(f"{name} step", fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
    axes[-1].set_xlabel("time (s)")
    steps = rep.steps
    note = "project: " + ", ".join(
        f"{k} rise {m.rise_s:.2f} s / settling {m.settling_s:.2f} s" for k, m in steps.items()
    )
    _caption(fig, "fig_8_5", note)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig


def _attitude_figure(rep: Reproduction, key: str, names: tuple[str, ...], title: str) -> Figure:
    t = rep.flight.t_s
    truth = np.degrees(rep.flight.state[:, 9:12])
    fig = Figure(figsize=(7, 8))
    axes = fig.subplots(3, 1, sharex=True)
    for i, (ax, angle) in enumerate(zip(axes, ("phi", "theta", "psi"), strict=True)):
        ax.plot(t, truth[:, i], "k", lw=1.2, label="Ideal sensor")
        # Dashes tell apart estimators that coincide (improved and extended on phi, theta).
        for name, style in zip(names, ("-", "--", ":"), strict=False):
            ax.plot(
                t,
                np.degrees(rep.estimates[name][:, i]),
                style,
                lw=0.8,
                label=ESTIMATORS[name].label,
            )
        ax.set_ylabel(f"{angle} (deg)")
    axes[0].set_title(title, fontsize=10)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("time (s)")
    stats = ", ".join(
        f"{ESTIMATORS[n].label}: MSE "
        + "/".join(f"{rep.stats[n][a].mse:.1f}" for a in ("phi", "theta", "psi"))
        for n in names
    )
    _caption(fig, key, f"project, seed {rep.seed}: {stats} deg^2 (phi/theta/psi)")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig


def _fig_10_5(rep: Reproduction) -> Figure:
    fig = Figure(figsize=(8, 6))
    axes = fig.subplots(2, 2)
    for ax, (label, (t, y)) in zip(axes.ravel(), rep.discrete_response.items(), strict=True):
        if label == "height":
            ax.step(t, y, where="post", label="Response")
            ax.axhline(1.0, ls="--", color="C1", label="Reference")
            ax.set_ylabel("height (m)")
        else:
            ax.step(t, np.degrees(y), where="post", label="Response")
            ax.axhline(0.0, ls="--", color="C1", label="Reference")
            ax.set_ylabel(f"{label} (deg)")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=7)
    modulus = np.abs(rep.design.poles8_lqrd).max()
    _caption(
        fig,
        "fig_10_5",
        f"project: 8-state lqrd of eq 10.1/10.3 (the A.4 gains), T = {rep.design.period_s} s, "
        f"largest pole modulus {modulus:.4f}",
    )
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig


def write_report(rep: Reproduction, directory: Path) -> list[Path]:
    """Write the five figures as PNG under ``directory`` (created if needed).

    Parameters
    ----------
    rep : Reproduction
        The results.
    directory : pathlib.Path
        Output directory.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    directory.mkdir(parents=True, exist_ok=True)
    figures = {
        "fig_8_5": _fig_8_5(rep),
        "fig_9_3": _attitude_figure(
            rep,
            "fig_9_3",
            ("first_complementary", "passive_complementary"),
            "Attitude Estimation with Complementary Filters",
        ),
        "fig_9_4": _attitude_figure(
            rep, "fig_9_4", ("passive_bias",), "Attitude Estimation with Bias Compensation"
        ),
        "fig_9_8": _attitude_figure(
            rep,
            "fig_9_8",
            ("linear_kalman", "improved_kalman", "ekf"),
            "Attitude Estimation via Kalman Filter",
        ),
        "fig_10_5": _fig_10_5(rep),
    }
    written = []
    for key in FIGURES:
        path = directory / f"{key}.png"
        figures[key].savefig(path, dpi=110)
        written.append(path)
    return written
