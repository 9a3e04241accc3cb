"""Forward selection over the candidate library with a four-test acceptance.

A candidate enters only if it passes every test, all on the prewhitened stacked system:

1. information criterion: chi-square gain minus ``k ln n`` minus a look-elsewhere penalty of
   ``2 ln(grid size)`` for a profiled parameter, at least :data:`IC_MIN`;
2. blocked cross-validation: fitted on four time blocks, the fifth predicted better, with a
   total held-out gain of at least :data:`CV_MIN` and gains in most blocks that carry it;
3. a robust (Newey-West) Wald statistic of at least :data:`WALD_MIN` (|t| >= 5 for one);
4. the physically right sign and a size worth reporting (each candidate's own rule).

The accepted set is refitted jointly (each profiled parameter re-profiled given the others).
Candidates whose gain comes within :data:`TIE_CHI2` of the winner's are reported with it as
"cannot be told apart from this flight".
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from quadgs.analyzer.effects import Candidate, Design
from quadgs.analyzer.fit import CV_BLOCKS, LinearFit, Stack, heldout_predict, solve, two_stage
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import conflicts, preferences

IC_MIN = 25.0
CV_MIN = 10.0
WALD_MIN = 25.0
TIE_CHI2 = 10.0
MAX_EFFECTS = 4
#: A later effect must also gain this fraction of the first one's chi-square: a strong
#: effect's small shape error (or a side effect the library models differently) must not
#: be read as a second effect.
SECONDARY_FRACTION = 0.01


@dataclass
class Term:
    """A candidate at its fitted nonlinear value, with its processed regressors."""

    cand: Candidate
    theta: object
    design: Design
    X: np.ndarray
    offset: np.ndarray
    theta_se: float = 0.0
    profile: list[tuple[float, float]] = field(default_factory=list)


@dataclass
class Scored:
    """A candidate's best fit on top of the accepted terms, with its test results."""

    term: Term
    chi2_gain: float
    ic_gain: float
    fit: LinearFit
    beta: np.ndarray
    se: np.ndarray
    wald: float = 0.0
    cv_gains: np.ndarray = field(default_factory=lambda: np.zeros(CV_BLOCKS))
    reason: str = ""

    @property
    def accepted(self) -> bool:
        """True if every test passed."""
        return not self.reason


def _stack_term(stack: Stack, design: Design) -> tuple[np.ndarray, np.ndarray]:
    X = np.column_stack([stack.vector(c) for c in design.linear]) if design.linear else None
    X = X if X is not None else np.zeros((stack.n, 0))
    if design.instruments and X.shape[1]:
        Z = np.column_stack([stack.instrument_vector(c) for c in design.instruments])
        X = two_stage(X, Z)
    off = stack.vector(design.offset) if design.offset else np.zeros(stack.n)
    return X, off


def build_term(stack: Stack, basis: Basis, cand: Candidate, theta: object) -> Term:
    """The candidate's processed regressors at ``theta`` (cached on the basis)."""
    key = ("term", cand.label, theta)
    if key not in basis.cache:
        design = cand.design(basis, theta)
        X, off = _stack_term(stack, design)
        basis.cache[key] = (design, X, off)
    design, X, off = basis.cache[key]  # type: ignore[misc]
    return Term(cand, theta, design, X, off)


def combined(terms: Sequence[Term], n: int) -> tuple[np.ndarray, np.ndarray]:
    """All terms' linear columns side by side and their offsets summed."""
    cols = [t.X for t in terms if t.X.shape[1]]
    X = np.column_stack(cols) if cols else np.zeros((n, 0))
    off = np.zeros(n)
    for t in terms:
        off = off + t.offset
    return X, off


def _profile_se(values: list[float], rss: list[float], best: int) -> tuple[float, float]:
    """Parabola through the profile's minimum: the refined value and its standard error."""
    if len(values) < 3:
        return values[best], float("nan")
    i = min(max(best, 1), len(values) - 2)
    x = np.array(values[i - 1 : i + 2], dtype=float)
    y = np.array(rss[i - 1 : i + 2])
    a, b, _ = np.polyfit(x, y, 2)
    if a <= 0:
        return values[best], float(abs(x[2] - x[0]))
    vertex = float(np.clip(-b / (2 * a), x[0], x[2]))
    return vertex, float(1.0 / np.sqrt(a))


def fit_candidate(stack: Stack, basis: Basis, cand: Candidate, accepted: Sequence[Term]) -> Scored:
    """Profile and refine a candidate on top of ``accepted``; returns its best fit."""
    X0, off0 = combined(accepted, stack.n)
    base = solve(stack.y - off0, X0, hac=False)
    grid = list(cand.grid(basis))
    best: tuple[float, Term, LinearFit] | None = None
    rss_curve: list[float] = []
    for theta in grid:
        term = build_term(stack, basis, cand, theta)
        for _ in range(4):
            fit = solve(stack.y - off0 - term.offset, np.column_stack([X0, term.X]), hac=False)
            new = cand.refine(term.theta, fit.beta[X0.shape[1] :])
            if new is None or abs(float(new) - float(term.theta or 0.0)) < 1e-3:  # type: ignore[arg-type]
                break
            term = build_term(stack, basis, cand, new)
        rss_curve.append(fit.rss)
        if best is None or fit.rss < best[0]:
            best = (fit.rss, term, fit)
    assert best is not None
    _, term, fit = best
    n_grid = len(grid)
    if n_grid > 1 and all(isinstance(g, int | float) for g in grid):
        ib = int(np.argmin(rss_curve))
        value, se = _profile_se([float(g) for g in grid], rss_curve, ib)  # type: ignore[arg-type]
        term.theta_se = se
        term.profile = [(float(g), r) for g, r in zip(grid, rss_curve, strict=True)]  # type: ignore[arg-type]
        if term.design.offset is not None and value != float(grid[ib]):  # type: ignore[arg-type]
            rounded = type(grid[ib])(round(value) if isinstance(grid[ib], int) else value)
            term = build_term(stack, basis, cand, rounded)
            term.theta_se = se
            term.profile = [(float(g), r) for g, r in zip(grid, rss_curve, strict=True)]  # type: ignore[arg-type]
    fit = solve(stack.y - off0 - term.offset, np.column_stack([X0, term.X]))
    k = max(1, term.X.shape[1]) + term.cand.extra_dof(term.theta)
    chi2_gain = base.rss - fit.rss
    ic_gain = chi2_gain - k * np.log(stack.n) - (2 * np.log(n_grid) if n_grid > 1 else 0.0)
    nb = X0.shape[1]
    beta = fit.beta[nb:]
    se = np.sqrt(np.maximum(np.diag(fit.cov_hac)[nb:], 0.0))
    return Scored(term, float(chi2_gain), float(ic_gain), fit, beta, se)


def test_candidate(stack: Stack, basis: Basis, scored: Scored, accepted: Sequence[Term]) -> Scored:
    """Run the four acceptance tests; sets ``scored.reason`` ('' when accepted)."""
    term = scored.term
    X0, off0 = combined(accepted, stack.n)
    if scored.ic_gain < IC_MIN:
        scored.reason = f"information-criterion gain {scored.ic_gain:.0f} < {IC_MIN:.0f}"
        return scored
    # Robust Wald statistic; a fixed offset is tested as a free coefficient on itself.
    if term.X.shape[1]:
        m = term.design.tested or term.X.shape[1]
        cov = scored.fit.cov_hac[X0.shape[1] : X0.shape[1] + m, X0.shape[1] : X0.shape[1] + m]
        beta = scored.beta[:m]
        scored.wald = float(beta @ np.linalg.pinv(cov) @ beta)
    else:
        fit = solve(stack.y - off0, np.column_stack([X0, term.offset]))
        b, s = fit.beta[-1], np.sqrt(max(fit.cov_hac[-1, -1], 1e-300))
        scored.wald = float((b / s) ** 2)
        if not 0.5 <= b <= 1.6:
            scored.reason = f"the profiled model needs a factor {b:.2f}, not about 1"
            return scored
    if scored.wald < WALD_MIN:
        scored.reason = f"robust Wald statistic {scored.wald:.1f} < {WALD_MIN:.0f}"
        return scored
    scored.cv_gains = _cv(stack, X0, off0, term, nuisance_mask(accepted))
    total = float(scored.cv_gains.sum())
    informative = np.abs(scored.cv_gains) > 1.0
    wins = int(np.sum(scored.cv_gains[informative] > 0))
    if total < CV_MIN or wins < max(1, int(np.ceil(0.6 * informative.sum()))):
        scored.reason = (
            f"held-out gain {total:.1f} ({wins} of {int(informative.sum())} blocks better)"
        )
        return scored
    reason = term.cand.implausible(basis, term.theta, scored.beta, scored.se)
    if reason:
        scored.reason = "not physical or too small: " + reason
    return scored


def nuisance_mask(terms: Sequence[Term]) -> np.ndarray:
    """Which columns of :func:`combined` are nuisance (past each design's ``tested``)."""
    parts = []
    for t in terms:
        m = t.X.shape[1]
        tested = m if t.design.tested is None else t.design.tested
        parts.append(np.arange(m) >= tested)
    return np.concatenate(parts) if parts else np.zeros(0, bool)


def _cv(
    stack: Stack, X0: np.ndarray, off0: np.ndarray, term: Term, nuis0: np.ndarray
) -> np.ndarray:
    y0 = stack.y - off0
    y1 = y0 - term.offset
    nuis_t = nuisance_mask([term])
    # Both models get every nuisance column (the candidate's too), refitted on the held-out
    # block: the gain is the tested coefficients' alone.
    Xb = np.column_stack([X0, term.X[:, nuis_t]])
    nb = np.concatenate([nuis0, np.ones(int(nuis_t.sum()), bool)])
    X1 = np.column_stack([X0, term.X])
    n1 = np.concatenate([nuis0, nuis_t])
    gains = np.zeros(CV_BLOCKS)
    for b in range(CV_BLOCKS):
        test = stack.block == b
        rss = []
        for y, X, nuis in ((y0, Xb, nb), (y1, X1, n1)):
            e = heldout_predict(y, X, ~test, nuis)
            rss.append(float(e @ e))
        gains[b] = rss[0] - rss[1]
    return gains


def _excluded(cand: Candidate, accepted: Sequence[Term]) -> bool:
    return any(conflicts(cand, t.cand) for t in accepted)


def _prefer_listed_first(scored: list[Scored]) -> None:
    """Move the leader of a registry preference pair ahead of the other on a tie."""
    for first, second in preferences():
        pos = {s.term.cand.effect: i for i, s in reversed(list(enumerate(scored)))}
        if first in pos and second in pos and pos[second] < pos[first]:
            a, b = scored[pos[first]], scored[pos[second]]
            if a.chi2_gain >= b.chi2_gain - TIE_CHI2:
                scored.insert(pos[second], scored.pop(pos[first]))


@dataclass
class Selection:
    """The outcome of forward selection."""

    terms: list[Term]
    scores: list[Scored]
    ties: list[list[str]]
    rounds: list[list[Scored]]
    #: Candidates that could not be evaluated on this flight, with the reason.
    failed: dict[str, str] = field(default_factory=dict)


def forward_select(
    stack: Stack,
    basis: Basis,
    candidates: Sequence[Candidate],
    progress: Callable[[int], object] | None = None,
) -> Selection:
    """Forward selection with the four tests, then a joint refit.

    Parameters
    ----------
    stack : Stack
        The prepared stacked system.
    basis : Basis
        The flight's regressors.
    candidates : sequence of Candidate
        The library.
    progress : callable, optional
        Called with 1 after each candidate evaluation.

    Returns
    -------
    Selection
    """
    accepted: list[Term] = []
    scores: list[Scored] = []
    ties: list[list[str]] = []
    rounds: list[list[Scored]] = []
    failed: dict[str, str] = {}
    for _ in range(MAX_EFFECTS):
        fixed = _nuisance_fixed(stack, accepted)
        scored = []
        for cand in candidates:
            if cand.label not in failed and not _excluded(cand, accepted):
                try:
                    scored.append(fit_candidate(stack, basis, cand, fixed))
                except (ValueError, ArithmeticError, IndexError, np.linalg.LinAlgError) as error:
                    # A recording unlike any seen (an odd flight shape) must cost one
                    # candidate, said in the result, not the whole analysis.
                    failed[cand.label] = f"{type(error).__name__}: {error}"[:200]
            if progress:
                progress(1)
        scored.sort(key=lambda s: -s.ic_gain)
        _prefer_listed_first(scored)
        rounds.append(scored)
        winner = None
        floor = SECONDARY_FRACTION * scores[0].chi2_gain if scores else 0.0
        for s in scored[:6]:
            test_candidate(stack, basis, s, fixed)
            if s.accepted and s.ic_gain < floor:
                s.reason = f"gain {s.ic_gain:.0f} under 1 % of the first effect's"
            if s.accepted:
                winner = s
                break
        if winner is None:
            break
        tie = [
            s.term.cand.label
            for s in scored
            if s is not winner
            and s.term.cand.effect != winner.term.cand.effect
            and s.chi2_gain >= winner.chi2_gain - TIE_CHI2
            and not s.term.cand.implausible(basis, s.term.theta, s.beta, s.se)
        ]
        accepted.append(winner.term)
        scores.append(winner)
        ties.append(tie)
    if len(accepted) > 1:
        accepted, scores = _joint_refit(stack, basis, accepted, scores)
    return Selection(accepted, scores, ties, rounds, failed)


def _nuisance_fixed(stack: Stack, terms: list[Term]) -> list[Term]:
    """The accepted terms with their nuisance columns held at the joint fit (as an offset).

    A later round fits every candidate on top of the accepted terms, many times over its
    profile grid; dozens of nuisance columns would multiply that cost, and with them free
    a later candidate could only gain what they do not already absorb. The joint refit
    frees them again.
    """
    if all(t.design.tested is None for t in terms):
        return terms
    X, off = combined(terms, stack.n)
    beta = solve(stack.y - off, X, hac=False).beta
    out = []
    k = 0
    for t in terms:
        m = t.X.shape[1]
        b = beta[k : k + m]
        k += m
        n = t.design.tested
        if n is None:
            out.append(t)
            continue
        offset = t.offset + t.X[:, n:] @ b[n:]
        out.append(Term(t.cand, t.theta, t.design, t.X[:, :n], offset, t.theta_se, t.profile))
    return out


def _joint_refit(
    stack: Stack, basis: Basis, terms: list[Term], scores: list[Scored]
) -> tuple[list[Term], list[Scored]]:
    terms = list(terms)
    new_scores = list(scores)
    for i, term in enumerate(terms):
        others = terms[:i] + terms[i + 1 :]
        s = fit_candidate(stack, basis, term.cand, others)
        s.wald, s.cv_gains = scores[i].wald, scores[i].cv_gains
        terms[i] = s.term
        new_scores[i] = s
    return terms, new_scores


def final_fit(stack: Stack, terms: Sequence[Term]) -> LinearFit:
    """The joint least-squares fit of all accepted terms."""
    X, off = combined(terms, stack.n)
    return solve(stack.y - off, X)
