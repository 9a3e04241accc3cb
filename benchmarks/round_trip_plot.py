"""The round-trip benchmarks' picture: cumulative distributions on a log time axis.

On a shared machine the tail is the story, so the whole distribution is drawn rather than a
median and a p99.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def plot_round_trips(
    path: str,
    rows: Sequence[tuple[str, np.ndarray]],
    marker_s: float | None = None,
    marker_label: str = "",
) -> None:
    """Write a PNG of each row's round-trip distribution.

    Parameters
    ----------
    path : str
        The PNG to write.
    rows : sequence of (label, round trips [s])
        One curve each.
    marker_s : float, optional
        A reference time [s] drawn as a dashed vertical line (e.g. an air time).
    marker_label : str
        Its legend entry.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for label, t in rows:
        ax.plot(np.sort(t) * 1e6, np.linspace(0, 1, len(t)), label=label)
    if marker_s is not None:
        ax.axvline(marker_s * 1e6, color="k", ls="--", label=marker_label)
    ax.set_xscale("log")
    ax.set_xlabel("round trip of a 3-byte packet [us]")
    ax.set_ylabel("fraction of samples")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"plot: {path}")
