"""Each finding's evidence on held-out time: the residual it removes, before and after.

The accepted model is fitted jointly with one time block held out (the blocked
cross-validation of :mod:`quadgs.analyzer.fit`: :data:`~quadgs.analyzer.fit.CV_BLOCKS` blocks)
and predicts that block; every sample is predicted by a fit that did not see it. For finding
``k`` on its channel, *before* is the recording's residual against the nominal model with
every other finding's held-out prediction removed, *after* the same with finding ``k``'s as
well: the difference is what that finding explains on data it was not fitted to. Nuisance
columns (a free per-flight drift) are refitted on the held-out block, as the held-out RMS of
the findings is computed (:func:`quadgs.analyzer.fit.heldout_predict`).

Results are in the channel's own units; :mod:`quadgs.analyzer.report` draws them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.fit import CV_BLOCKS, Stack, project, solve
from quadgs.analyzer.locate import Windows, window_values
from quadgs.analyzer.select import Term, combined, nuisance_mask

#: Channels read as 1 s windows (the others, such as the rest readings and the take-off's
#: compass channels, are drawn sample by sample).
WINDOWED = ("z", "p", "q", "r", "az", "heading", "thrust", "fx", "fy")


@dataclass(frozen=True)
class Evidence:
    """One finding's channel residual on held-out time, without and with the finding.

    Attributes
    ----------
    channel : str
        The finding's lead channel.
    t_s : numpy.ndarray
        The channel's sample times [s].
    before, after : numpy.ndarray
        Residual at each sample [channel unit]: recording minus nominal minus the other
        findings (before), minus this one too (after), all predicted on held-out blocks.
    windows_before, windows_after : Windows or None
        The same as 1 s window estimates (channels with windows only).
    """

    channel: str
    t_s: np.ndarray
    before: np.ndarray
    after: np.ndarray
    windows_before: Windows | None
    windows_after: Windows | None

    @property
    def has_windows(self) -> bool:
        """Whether there are 1 s window estimates to show (a flight too short or too gappy
        for any window has none)."""
        return (
            self.windows_before is not None
            and self.windows_after is not None
            and len(self.windows_before.value) > 0
        )

    def rms(self) -> tuple[float, float]:
        """RMS of before and after [channel unit]: of the windows where there are windows
        (the level a person reads off the plot), else of the samples."""
        if self.has_windows:
            return (
                float(np.sqrt(np.mean(self.windows_before.value**2))),
                float(np.sqrt(np.mean(self.windows_after.value**2))),
            )
        return float(np.sqrt(np.mean(self.before**2))), float(np.sqrt(np.mean(self.after**2)))


def heldout_contributions(stack: Stack, terms: Sequence[Term]) -> list[dict[str, np.ndarray]]:
    """Each term's held-out contribution per channel, in channel units.

    Returns
    -------
    list of dict
        One per term: channel name -> value at each of the channel's samples, from the joint
        fit of all terms on the blocks that do not hold the sample.
    """
    X, off = combined(terms, stack.n)
    nuisance = nuisance_mask(terms)
    y = stack.y - off
    # Column -> (term, raw columns by channel); the fixed offsets need no fit.
    owners = [(k, col) for k, t in enumerate(terms) for col in t.design.linear]
    out: list[dict[str, np.ndarray]] = []
    for t in terms:
        fixed = {c: np.array(v, float) for c, v in (t.design.offset or {}).items()}
        out.append({c: fixed.get(c, np.zeros(stack.preps[c].channel.n)) for c in stack.names})
    if not X.shape[1]:
        return out
    columns = [
        {c: _free_of_levels(stack, c, v) for c, v in col.items() if c in stack.preps}
        for _, col in owners
    ]
    for b in range(CV_BLOCKS):
        test = stack.block == b
        beta = solve(y, X, ~test, hac=False).beta.copy()
        if nuisance.any():
            # As fit.heldout_predict: the nuisance set by the block's own data.
            e = y[test] - X[test][:, ~nuisance] @ beta[~nuisance]
            beta[nuisance] = np.linalg.lstsq(X[test][:, nuisance], e, rcond=None)[0]
        for j, (k, _) in enumerate(owners):
            for name, column in columns[j].items():
                rows = test[stack.offsets[name]]
                out[k][name][rows] += beta[j] * column[rows]
    return out


def _free_of_levels(stack: Stack, name: str, v: object) -> np.ndarray:
    """A raw column without its part in the channel's free per-segment levels.

    A column may carry a large component that the free levels absorb (the fit never sees
    it); with a block's coefficient a per cent off, that component would jump at the block's
    edges within a segment. Channels whose level is a random walk keep the raw column.
    """
    ch = stack.preps[name].channel
    full = np.array(np.broadcast_to(np.asarray(v, float), (ch.n,)))
    return project(ch, full) if ch.level_ratio == 0 else full


def finding_evidence(
    stack: Stack, terms: Sequence[Term], channels: Sequence[str]
) -> list[Evidence | None]:
    """The held-out evidence of each term on its channel (``channels[k]`` for term ``k``).

    Returns
    -------
    list of Evidence or None
        None where the channel is not in the fitted stack.
    """
    parts = heldout_contributions(stack, terms)
    out: list[Evidence | None] = []
    for k, name in enumerate(channels):
        if name not in stack.preps:
            out.append(None)
            continue
        ch = stack.preps[name].channel
        others = sum((p[name] for j, p in enumerate(parts) if j != k), np.zeros(ch.n))
        before = ch.y - others
        after = before - parts[k][name]
        if ch.n >= 50 and name in WINDOWED:
            wins = window_values(ch, before), window_values(ch, after)
            out.append(Evidence(name, ch.t_s, before, after, *wins))
            continue
        if ch.level_ratio == 0:
            # The per-segment levels the fit leaves free, as the windows remove them.
            before, after = project(ch, before), project(ch, after)
        out.append(Evidence(name, ch.t_s, before, after, None, None))
    return out
