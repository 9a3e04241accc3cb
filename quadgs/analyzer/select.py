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

import functools
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field

import numpy as np

from quadgs.analyzer.effects import Candidate, Design
from quadgs.analyzer.fit import (
    CV_BLOCKS,
    Block,
    LinearFit,
    Normal,
    Stack,
    extrapolated,
    heldout_predict,
    nuisance_refitted,
    two_stage,
)
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import BY_ID, conflicts, preferences, tie_between

IC_MIN = 25.0
CV_MIN = 10.0
WALD_MIN = 25.0
TIE_CHI2 = 10.0
MAX_EFFECTS = 8
#: Rounds of the stepwise search (a round may also drop a term accepted earlier).
MAX_ROUNDS = 12
#: A later effect's signal must carry at least this fraction of the power that each accepted
#: effect on its channels puts along its columns (:func:`_under_floor`; 0.0025: 5 % of the
#: amplitude): a strong effect's small shape error (or a side effect the library models
#: differently) must not be read as a second effect. A sagging pack beside a weak motor and a
#: payload is 6.9 % of the motor along its ramp.
SECONDARY_FRACTION = 0.0025
#: How the reason of a fit that passed the statistics but not the physical check begins.
NOT_PHYSICAL = "not physical or too small: "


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
    #: The tested columns as :meth:`Stack.unwhitened` gives them (computed on first use).
    unwhitened: np.ndarray | None = field(default=None, repr=False)
    #: What names ``X`` among the stack's column blocks (None: columns made for one fit).
    key: Hashable | None = None

    @property
    def block(self) -> Block:
        """``X`` as a named block (its products with other blocks are kept)."""
        return Block(self.key, self.X)


@dataclass
class Scored:
    """A candidate's best fit on top of the accepted terms, with its test results."""

    term: Term
    chi2_gain: float
    ic_gain: float
    fit: LinearFit
    beta: np.ndarray
    #: Where the candidate's own coefficients start in ``fit.beta``.
    first: int
    wald: float = 0.0
    cv_gains: np.ndarray = field(default_factory=lambda: np.zeros(CV_BLOCKS))
    reason: str = ""

    @property
    def accepted(self) -> bool:
        """True if every test passed."""
        return not self.reason

    @property
    def cov_hac(self) -> np.ndarray:
        """Robust covariance of ``beta`` (computed on first use: a candidate whose
        information criterion fails is never tested)."""
        skip = self.first - self.fit.robust_first
        return self.fit.cov_hac[skip:, skip:]

    @property
    def se(self) -> np.ndarray:
        """Robust standard errors of ``beta``, or the plain ones once the fit's arrays were
        dropped before the robust covariance was asked for (a round's fits are kept for
        their numbers: the plausibility checks of a tie or a preference read them later,
        and a size check is served by either; the Wald test reads ``cov_hac`` itself)."""
        if self.fit.robust_available:
            return np.sqrt(np.maximum(np.diag(self.cov_hac), 0.0))
        return np.sqrt(np.maximum(np.diag(self.fit.cov)[self.first :], 0.0))


def _stack_term(stack: Stack, design: Design) -> tuple[np.ndarray, np.ndarray]:
    # Filled column by column: a spline nuisance has about a hundred columns.
    X = np.zeros((stack.n, len(design.linear)))
    for j, c in enumerate(design.linear):
        X[:, j] = stack.vector(c)
    if design.instruments and X.shape[1]:
        # Only the channels the instruments are for: a column's part on another channel (the
        # yaw gyro's scale in the compass's take-off turn) is not driven by that channel's
        # noise and enters as it is.
        names = {name for c in design.instruments for name in c}
        rows = np.zeros(stack.n, bool)
        for name in names & set(stack.offsets):
            rows[stack.offsets[name]] = True
        Z = np.column_stack([stack.instrument_vector(c) for c in design.instruments])
        X = X.copy()
        X[rows] = two_stage(X[rows], Z[rows])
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
    return Term(cand, theta, design, X, off, key=key)


def combined(terms: Sequence[Term], n: int) -> tuple[np.ndarray, np.ndarray]:
    """All terms' linear columns side by side and their offsets summed."""
    cols = [t.X for t in terms if t.X.shape[1]]
    X = np.column_stack(cols) if cols else np.zeros((n, 0))
    return X, _offsets(terms, n)


def _offsets(terms: Sequence[Term], n: int) -> np.ndarray:
    """The terms' offsets summed."""
    off = np.zeros(n)
    for t in terms:
        off = off + t.offset
    return off


def _normal(stack: Stack, terms: Sequence[Term], rows: tuple[str, int] | None = None) -> Normal:
    """The terms' columns as one normal matrix, from the stack's kept products."""
    return Normal([t.block for t in terms], products=stack.products, rows=rows)


class Base:
    """The accepted terms as one model, computed once for every candidate fitted on top.

    A round fits and tests dozens of candidates on the same accepted terms: their stacked
    columns, offsets, the fit without the candidate and its held-out residuals per block do
    not change between them. Built from the terms alone, so it holds nothing stale: a
    different set of accepted terms is a different Base.

    Parameters
    ----------
    stack : Stack
        The prepared stacked system.
    terms : sequence of Term
        The accepted terms (nuisance already held fixed where the caller wants it).
    """

    def __init__(self, stack: Stack, terms: Sequence[Term]) -> None:
        self.terms = tuple(terms)
        self.n = stack.n
        self.offset = _offsets(self.terms, stack.n)
        #: The data less the accepted offsets.
        self.y = stack.y - self.offset
        #: The accepted columns' normal matrix: every candidate that only moves an offset
        #: (a delay, a motor time constant) is fitted with it, and every other one extends it.
        self.normal = _normal(stack, self.terms)
        self.fit = self.normal.fit(self.y, hac=False)
        self.nuisance = nuisance_mask(self.terms)
        self._cv_rss: np.ndarray | None = None
        self._block_normals: dict[int, Normal] = {}
        self._X: np.ndarray | None = None

    @property
    def X(self) -> np.ndarray:
        """The accepted columns side by side (made on first use; the fits use the blocks)."""
        if self._X is None:
            self._X = combined(self.terms, self.n)[0]
        return self._X

    def block_normal(self, stack: Stack, block: int) -> Normal:
        """The accepted columns' normal matrix without time block ``block``."""
        if block not in self._block_normals:
            self._block_normals[block] = _normal(stack, self.terms, ("train", block))
        return self._block_normals[block]

    def cv_rss(self, stack: Stack) -> np.ndarray:
        """Held-out residual sum of squares of this model alone, per time block."""
        if self._cv_rss is None:
            rss = np.zeros(CV_BLOCKS)
            for b in range(CV_BLOCKS):
                e = heldout_predict(
                    self.y, None, stack.block != b, self.nuisance, self.block_normal(stack, b)
                )
                rss[b] = float(e @ e)
            self._cv_rss = rss
        return self._cv_rss


def _as_base(stack: Stack, accepted: Sequence[Term] | Base) -> Base:
    return accepted if isinstance(accepted, Base) else Base(stack, accepted)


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


def fit_candidate(
    stack: Stack, basis: Basis, cand: Candidate, accepted: Sequence[Term] | Base
) -> Scored:
    """Profile and refine a candidate on top of ``accepted``; returns its best fit."""
    model = _as_base(stack, accepted)
    nb, base = model.normal.k, model.fit
    grid = list(cand.grid(basis))
    best: tuple[float, Term, LinearFit] | None = None
    rss_curve: list[float] = []
    for theta in grid:
        term = build_term(stack, basis, cand, theta)
        for _ in range(4):
            fit = _fit_on(model, term, hac=False)
            new = cand.refine(term.theta, fit.beta[nb:])
            if new is None or _moved(new, term.theta) < 1e-3:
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
    fit = _fit_on(model, term, hac=False)
    # Kept for its numbers and, for the few candidates a test reads it of, the robust
    # covariance: refitted from the columns the round and the basis keep anyway, so that
    # dozens of candidates per round hold no sample-sized arrays.
    fit.drop_arrays()
    fit.defer_robust(functools.partial(_robust_on, model, term), nb)
    k = max(1, term.X.shape[1]) + term.cand.extra_dof(term.theta)
    chi2_gain = base.rss - fit.rss
    ic_gain = chi2_gain - k * np.log(stack.n) - (2 * np.log(n_grid) if n_grid > 1 else 0.0)
    return Scored(term, float(chi2_gain), float(ic_gain), fit, fit.beta[nb:], nb)


def _moved(new: object, old: object) -> float:
    """How far a refined nonlinear parameter (a number or a tuple of them) moved."""
    before = np.asarray(0.0 if old is None else old, dtype=float)
    return float(np.max(np.abs(np.asarray(new, dtype=float) - before)))


def _fit_on(model: Base, term: Term, hac: bool) -> LinearFit:
    """``term`` fitted on top of ``model``'s columns (the robust covariance, when ``hac``,
    of the term's coefficients alone)."""
    y = model.y - term.offset
    # Only the offset moves: the accepted columns' normal matrix serves as it is.
    return model.normal.extend([term.block]).fit(y, hac=hac, robust_first=model.normal.k)


def _robust_on(model: Base, term: Term) -> np.ndarray:
    return _fit_on(model, term, hac=True).cov_hac


def test_candidate(
    stack: Stack, basis: Basis, scored: Scored, accepted: Sequence[Term] | Base
) -> Scored:
    """Run the four acceptance tests; sets ``scored.reason`` ('' when accepted)."""
    term = scored.term
    model = _as_base(stack, accepted)
    y0 = model.y
    if scored.ic_gain < IC_MIN:
        scored.reason = f"information-criterion gain {scored.ic_gain:.0f} < {IC_MIN:.0f}"
        return scored
    # Robust Wald statistic; a fixed offset is tested as a free coefficient on itself.
    if term.X.shape[1]:
        m = term.design.tested or term.X.shape[1]
        cov = scored.cov_hac[:m, :m]
        beta = scored.beta[:m]
        scored.wald = float(beta @ np.linalg.pinv(cov) @ beta)
    else:
        k0 = model.normal.k
        fit = model.normal.extend([Block(None, term.offset[:, None])]).fit(y0, robust_first=k0)
        b, s = fit.beta[-1], np.sqrt(max(fit.cov_hac[-1, -1], 1e-300))
        scored.wald = float((b / s) ** 2)
        low, high = OFFSET_FACTOR
        if not low <= b <= high:
            scored.reason = f"the profiled model needs a factor {b:.2f}, not about 1"
            return scored
        part = _offset_part_refused(stack, model, term)
        if part:
            scored.reason = part
            return scored
    if scored.wald < WALD_MIN:
        scored.reason = f"robust Wald statistic {scored.wald:.1f} < {WALD_MIN:.0f}"
        return scored
    scored.cv_gains = _cv(stack, model, term)
    total = float(scored.cv_gains.sum())
    informative = np.abs(scored.cv_gains) > 1.0
    wins = int(np.sum(scored.cv_gains[informative] > 0))
    most = wins >= max(1, int(np.ceil(0.6 * informative.sum())))
    if total < CV_MIN or not (most or _held_where_shown(stack, scored, informative)):
        scored.reason = (
            f"held-out gain {total:.1f} ({wins} of {int(informative.sum())} blocks better)"
        )
        return scored
    reason = term.cand.implausible(basis, term.theta, scored.beta, scored.se)
    if reason:
        scored.reason = NOT_PHYSICAL + reason
    return scored


#: Share of the candidate's fitted signal that the held-out blocks it improves must hold
#: when fewer than most informative blocks improve (:func:`_held_where_shown`).
CV_SIGNAL_SHARE = 0.6


def _held_where_shown(stack: Stack, scored: Scored, informative: np.ndarray) -> bool:
    """True when the informative blocks the candidate predicts better hold at least
    :data:`CV_SIGNAL_SHARE` of its fitted signal's power in the informative blocks.

    An effect shown by one manoeuvre (the yaw response in a take-off turn, with no yaw
    command after it) has its evidence in one time block; the others carry a few units of
    chi-square either way, from noise and from the small moves of a strong accepted term's
    coefficient it shares a channel with, and outvoted the block that shows the effect.
    Each block is weighed instead by how much of the effect it holds; the block that holds
    it is still predicted from the others only.
    """
    term = scored.term
    if term.X.shape[1]:
        m = term.design.tested or term.X.shape[1]
        signal = term.X[:, :m] @ scored.beta[:m]
    else:
        signal = term.offset
    power = np.bincount(stack.block, weights=signal**2, minlength=CV_BLOCKS)
    held = float(power[informative].sum())
    won = float(power[informative & (scored.cv_gains > 0)].sum())
    return held > 0 and won >= CV_SIGNAL_SHARE * held


#: Range of the factor a fixed offset (a candidate without free coefficients) may need on
#: top of the accepted model: about 1, or the offset is not what the residual holds.
OFFSET_FACTOR = (0.5, 1.6)
#: Robust standard errors by which one of an offset's channel groups must miss
#: :data:`OFFSET_FACTOR` to refuse it.
OFFSET_PART_SE = 3.0


def _offset_part_refused(stack: Stack, model: Base, term: Term) -> str:
    """Why a fixed offset's channel groups (``Candidate.offset_parts``) refuse it ('' if none).

    Each group gets a factor of its own beside the others; one whose factor lies outside
    :data:`OFFSET_FACTOR` by more than :data:`OFFSET_PART_SE` robust standard errors does
    not show the effect, whatever the other groups gained.
    """
    groups = term.cand.offset_parts
    offset = term.design.offset
    if len(groups) < 2 or not offset:
        return ""
    cols = [stack.vector({k: offset[k] for k in g if k in offset}) for g in groups]
    k0 = model.normal.k
    fit = model.normal.extend([Block(None, np.column_stack(cols))]).fit(model.y, robust_first=k0)
    k = len(groups)
    se = np.sqrt(np.maximum(np.diag(fit.cov_hac)[-k:], 0.0))
    low, high = OFFSET_FACTOR
    for g, b, e in zip(groups, fit.beta[-k:], se, strict=True):
        if b + OFFSET_PART_SE * e < low or b - OFFSET_PART_SE * e > high:
            return f"its {' '.join(g)} part needs a factor {b:.2f} +- {e:.2f}, not about 1"
    return ""


def nuisance_mask(terms: Sequence[Term]) -> np.ndarray:
    """Which columns of :func:`combined` are nuisance (past each design's ``tested``)."""
    parts = []
    for t in terms:
        m = t.X.shape[1]
        tested = m if t.design.tested is None else t.design.tested
        parts.append(np.arange(m) >= tested)
    return np.concatenate(parts) if parts else np.zeros(0, bool)


def _cv(stack: Stack, model: Base, term: Term) -> np.ndarray:
    """Held-out gain per time block of ``term`` on top of ``model``."""
    nuis_t = nuisance_mask([term])
    # Both models get every nuisance column (the candidate's too), refitted on the held-out
    # block: the gain is the tested coefficients' alone. Without nuisance of its own the
    # candidate's base model is the accepted terms alone, the same for every candidate of
    # a round. Each block's fits extend the accepted columns' normal matrix on its training
    # rows (a spline nuisance's hundred columns are multiplied once per flight, not per fit).
    y1 = model.y - term.offset
    n1 = np.concatenate([model.nuisance, nuis_t])
    gains = np.zeros(CV_BLOCKS)
    if not nuis_t.any():
        rss0 = model.cv_rss(stack)
        for b in range(CV_BLOCKS):
            # A candidate of an offset alone is fitted on the accepted columns only.
            normal = model.block_normal(stack, b).extend([term.block])
            e1 = heldout_predict(y1, None, stack.block != b, n1, normal)
            gains[b] = rss0[b] - float(e1 @ e1)
        return gains
    nuisance = Block(None if term.key is None else (term.key, "nuisance"), term.X[:, nuis_t])
    nb = np.concatenate([model.nuisance, np.ones(int(nuis_t.sum()), bool)])
    for b in range(CV_BLOCKS):
        train = stack.block != b
        without = model.block_normal(stack, b).extend([nuisance])
        with_term = model.block_normal(stack, b).extend([term.block])
        e = np.column_stack(
            [
                extrapolated(model.y, train, nb, without),
                extrapolated(y1, train, n1, with_term),
            ]
        )
        # The same nuisance columns in both models: refitted on the block in one go.
        e = nuisance_refitted(e, without.columns_on(nb, ~train))
        gains[b] = float(e[:, 0] @ e[:, 0]) - float(e[:, 1] @ e[:, 1])
    return gains


def _excluded(cand: Candidate, accepted: Sequence[Term]) -> bool:
    return any(conflicts(cand, t.cand) for t in accepted)


def _shared_column_margin(
    scored: Sequence[Scored], a: Scored, b: Scored, memo: dict[tuple[str, str], float]
) -> float:
    """How much more ``a``'s effect than ``b``'s gains on a column both share [chi-square].

    Two effects tied on their main columns (a gyro scale and an inertia in the roll and
    pitch rates) may each have a variant on one shared column (the yaw rate's scale), where
    one of them also reads a channel the other does not (the yaw gyro's scale the compass
    in the take-off turn). The difference of those variants' gains is then evidence the
    tied pair lacks. Once the shared column is taken (a yaw torque accepted first), those
    variants are no longer fitted: the margin of the last round that fitted both stands
    (``memo``, by effect pair); 0 when no round has.
    """

    def shared(of: Scored) -> dict[str, float]:
        return {
            s.term.cand.shared_column: s.chi2_gain
            for s in scored
            if s.term.cand.effect == of.term.cand.effect and s.term.cand.shared_column
        }

    sa, sb = shared(a), shared(b)
    common = sorted(sa.keys() & sb.keys())
    pair = (a.term.cand.effect, b.term.cand.effect)
    if common:
        memo[pair] = sa[common[0]] - sb[common[0]]
        memo[pair[::-1]] = -memo[pair]
    return memo.get(pair, 0.0)


def _best_plausible(basis: Basis, scored: Sequence[Scored], effect: str) -> Scored | None:
    """``effect``'s best-ranked variant above :data:`IC_MIN` whose fit is physical, or None.

    The variant the round would accept of that effect: a variant refused as not physical
    leaves its place to the next one of the same effect (an every-axis inertia at 2.1 times
    nominal, then the roll and pitch inertia).
    """
    for s in scored:
        if s.term.cand.effect != effect or s.ic_gain < IC_MIN:
            continue
        if not s.term.cand.implausible(basis, s.term.theta, s.beta, s.se):
            return s
    return None


def _prefer_listed_first(
    basis: Basis, scored: list[Scored], memo: dict[tuple[str, str], float]
) -> None:
    """Move the leader of a registry preference pair ahead of the other on a tie.

    The listed leader, unless the pair's variants on a shared column separate them
    (:func:`_shared_column_margin` beyond :data:`TIE_CHI2`): then the one they favour. Each
    effect is represented by its best physical variant (:func:`_best_plausible`): compared
    with the other's top-ranked variant alone, a leader lost to the other's next variant
    whenever the top one was refused as not physical. The leader goes ahead of every
    variant of the other effect.
    """
    for first, second in preferences():
        a, b = (_best_plausible(basis, scored, e) for e in (first, second))
        if a is None or b is None:
            continue
        lead, other = (b, a) if _shared_column_margin(scored, b, a, memo) > TIE_CHI2 else (a, b)
        i = next(k for k, s in enumerate(scored) if s is lead)
        j = next(k for k, s in enumerate(scored) if s.term.cand.effect == other.term.cand.effect)
        if j < i and lead.chi2_gain >= other.chi2_gain - TIE_CHI2:
            scored.insert(j, scored.pop(i))


@dataclass
class Selection:
    """The outcome of forward selection."""

    terms: list[Term]
    scores: list[Scored]
    ties: list[list[str]]
    rounds: list[list[Scored]]
    #: Candidates that could not be evaluated on this flight, with the reason.
    failed: dict[str, str] = field(default_factory=dict)


#: Candidates tested per round, best information-criterion gain first (not counting those
#: that fail only the physical check, up to twice as many in all).
TESTED_PER_ROUND = 6


def _tested_alone(stack: Stack, basis: Basis, cand: Candidate, others: Sequence[Term]) -> Scored:
    """``cand`` refitted and tested as if it were added last to ``others``."""
    model = Base(stack, _nuisance_fixed(stack, list(others)))
    return test_candidate(stack, basis, fit_candidate(stack, basis, cand, model), model)


def _backward(
    stack: Stack,
    basis: Basis,
    accepted: list[Term],
    scores: list[Scored],
    ties: list[list[str]],
    trace: Trace = None,
) -> list[str]:
    """Drop accepted terms that no longer pass their tests given all the others.

    A term accepted early can owe its gain to an effect found later (a mass change at one
    moment standing in for a battery ramp or the ground effect): once the later effect is
    in, the early one is tested again as if it were added last, the weakest first, and
    leaves when it fails. Returns the labels removed.
    """
    removed: list[str] = []
    while len(accepted) > 1:
        retest = []
        for i, term in enumerate(accepted[:-1]):
            others = accepted[:i] + accepted[i + 1 :]
            retest.append((i, _tested_alone(stack, basis, term.cand, others)))
        # A term whose held-out total still stands stays (the block vote alone is for
        # entering, where :func:`_better_of_kind` may already have waived it).
        failing = [(s.ic_gain, i) for i, s in retest if not s.accepted and not _held_out_only(s)]
        # A term whose absence drives a term that stands on its own to a size no vehicle
        # shows stays: a weak motor that fails its robust Wald beside an inertia, with that
        # inertia then fitted 99 % low to carry the motor's moment, is what the motor
        # explains, not a stand-in. (A term that fails too may become unphysical, too small
        # say, once its partner goes: it leaves next.)
        standing = {t.cand.label for t in accepted} - {accepted[i].cand.label for _, i in failing}
        before = set(_implausible_jointly(stack, basis, accepted)) if failing else set()
        worst = next(
            (
                i
                for _, i in sorted(failing)
                if not (
                    set(_implausible_jointly(stack, basis, accepted[:i] + accepted[i + 1 :]))
                    - before
                )
                & standing
            ),
            None,
        )
        if worst is None:
            return removed
        removed.append(accepted[worst].cand.label)
        if trace:
            why = next(s for i, s in retest if i == worst)
            trace(
                f"  backward: {accepted[worst].cand.label} leaves; on the others {described(why)}"
            )
        del accepted[worst], scores[worst], ties[worst]
    return removed


def _implausible_jointly(stack: Stack, basis: Basis, terms: Sequence[Term]) -> list[str]:
    """The labels of ``terms`` whose physical check fails on their joint fit."""
    fit = _normal(stack, terms).fit(stack.y - _offsets(terms, stack.n), hac=False)
    se = np.sqrt(np.maximum(np.diag(fit.cov), 0.0))
    out = []
    k = 0
    for t in terms:
        m = t.X.shape[1]
        if t.cand.implausible(basis, t.theta, fit.beta[k : k + m], se[k : k + m]):
            out.append(t.cand.label)
        k += m
    return out


def _signal_columns(stack: Stack, term: Term) -> np.ndarray:
    """``term``'s tested columns (its offset, for a candidate that moves only an offset) in
    :meth:`Stack.unwhitened` form, kept on the term."""
    if term.unwhitened is None:
        m = term.design.tested or term.X.shape[1]
        cols = term.design.linear[:m] if m else [term.design.offset or {}]
        term.unwhitened = np.column_stack([stack.unwhitened(c) for c in cols])
    return term.unwhitened


def _signals(stack: Stack, s: Scored, scores: Sequence[Scored]) -> list[np.ndarray]:
    """What ``s``'s tested coefficients (or its offset) add to the model, unwhitened, and
    then what each accepted effect of ``scores`` adds beside it (their coefficients of
    ``s``'s fit: fitted before ``s`` was in, a weak motor had also taken part of a
    payload's thrust)."""
    out = []
    k = 0
    for term, beta in [(t.term, None) for t in scores] + [(s.term, s.beta)]:
        U = _signal_columns(stack, term)
        m = term.design.tested or term.X.shape[1]
        b = s.fit.beta[k : k + m] if beta is None else beta[:m]
        k += m if beta is None else 0
        out.append(U @ b if m else U[:, 0])
    return [out[-1], *out[:-1]]


def _under_floor(stack: Stack, s: Scored, scores: Sequence[Scored]) -> str:
    """Why ``s`` is too small beside an accepted effect to be told from its shape error, or
    '' when it is not.

    A strong effect's small shape error (or a side effect the library models differently)
    shows in its own channels, along the columns of candidates that resemble it. ``s``
    must therefore add at least :data:`SECONDARY_FRACTION` of the power that each accepted
    effect reading its channels puts along ``s``'s own columns. Both are compared in the
    channels' own time course (:meth:`Stack.unwhitened`), not in chi-square: the
    whitening filter weighs slow and fast shapes differently and is re-read from the
    accepted model's residual, which once took a weak motor's chi-square from 3e4 to 7.5e6
    and with it a chi-square floor over a sagging pack's gain. A candidate on other channels
    (the heading at rest beside a motor's thrust), or one whose columns the effect's signal
    does not enter, meets no floor from it.
    """
    mine = _shows_in(s.term.cand)
    own = _signal_columns(stack, s.term)
    mine_signal, *signals = _signals(stack, s, scores)
    power = float(mine_signal @ mine_signal)
    for other, theirs in zip(scores, signals, strict=True):
        if not mine & _shows_in(other.term.cand):
            continue
        coef, *_ = np.linalg.lstsq(own, theirs, rcond=None)
        along = own @ coef
        reach = float(along @ along)
        if power < SECONDARY_FRACTION * reach:
            return (
                f"its signal is {np.sqrt(power / reach):.1%} of {other.term.cand.label}'s along "
                f"its columns (under {np.sqrt(SECONDARY_FRACTION):.0%}: that effect's shape "
                "error)"
            )
    return ""


def _read_by(x: Candidate | str) -> set[str]:
    """The channels a candidate reads (its variant's, where the effect declares them), or
    an effect's (all its candidates')."""
    if isinstance(x, str):
        return set(BY_ID[x].channels)
    return set(BY_ID[x.effect].channels_of(x.variant))


def _shows_in(cand: Candidate) -> set[str]:
    """The channels a candidate's fit reads, and the heading wherever it reads the yaw rate
    (the compass integrates what a yaw-rate error leaves)."""
    channels = _read_by(cand) - set(BY_ID[cand.effect].minor_channels)
    return channels | {"heading"} if "r" in channels else channels


def _same_residual(a: Candidate | str, b: Candidate | str) -> bool:
    """True if effects ``a`` and ``b`` read a channel in common (their minor ones included).

    Two candidates can stand for each other only where they explain the same residual: a
    range offset seen at rest and a motor lag seen in flight that happen to gain alike are
    not a tie, and naming one as the other's would send the pilot to fly a useless test.
    A tie the registry declares (a compass offset at rest and soft iron) always counts.
    """
    ea, eb = (x if isinstance(x, str) else x.effect for x in (a, b))
    return bool(_read_by(a) & _read_by(b)) or tie_between(ea, eb) is not None


def _held_out_only(s: Scored) -> bool:
    """True if ``s`` failed only the held-out block vote, with a real held-out total gain."""
    return s.reason.startswith("held-out gain") and float(s.cv_gains.sum()) >= CV_MIN


def _better_of_kind(basis: Basis, winner: Scored, tested: Sequence[Scored]) -> Scored:
    """The winner, or a candidate of its family that explains the same thing clearly better.

    Two candidates of one family (a delay and a slower motor; a step in mass and a battery
    ramp) compete for the same residual. When one passed every test and the other failed
    only the held-out block vote while gaining clearly more in-sample and on held-out time
    in total, the other is the better reading of the flight.
    """
    best = winner
    for s in tested:
        if (
            s is not winner
            and s.term.cand.family == winner.term.cand.family
            and s.term.cand.effect != winner.term.cand.effect
            and _held_out_only(s)
            and s.chi2_gain > best.chi2_gain + TIE_CHI2
            and float(s.cv_gains.sum()) > float(best.cv_gains.sum()) + TIE_CHI2
            and not s.term.cand.implausible(basis, s.term.theta, s.beta, s.se)
        ):
            best = s
    if best is not winner:
        best.reason = ""
    return best


def _reprofiled(
    stack: Stack,
    basis: Basis,
    s: Scored,
    accepted: list[Term],
    model: Base,
    scores: Sequence[Scored],
) -> tuple[Scored, list[Term]] | None:
    """``s`` tested with the accepted terms' nonlinear parameters free to move.

    A profiled parameter chosen before ``s`` was in the model (a mass change time, a delay)
    may have bent to absorb part of what ``s`` explains. The accepted terms are re-profiled
    in the presence of ``s``; the columns that changed join ``s`` as nuisance (free in both
    models of the held-out test), so the tests judge ``s``'s own coefficients against the
    original model (``model``: ``accepted`` with their nuisance held fixed). Returns the
    scored candidate and the re-profiled terms, or None.
    """
    if not s.term.X.shape[1]:
        return None
    moved: list[Term] = []
    changed = False
    for i, term in enumerate(accepted):
        if len(list(term.cand.grid(basis))) < 2:
            moved.append(term)
            continue
        others = accepted[:i] + accepted[i + 1 :] + [s.term]
        new = fit_candidate(stack, basis, term.cand, _nuisance_fixed(stack, others)).term
        changed |= new.theta != term.theta
        moved.append(new)
    if not changed:
        return None
    extra = []
    for old, new in zip(accepted, moved, strict=True):
        if new.theta != old.theta:
            extra += [new.X] if new.X.shape[1] else []
            if np.any(new.offset != old.offset):
                extra.append((new.offset - old.offset)[:, None])
    m = s.term.design.tested or s.term.X.shape[1]
    own = s.term.X[:, :m]
    X = np.column_stack([own, s.term.X[:, m:], *extra])
    design = Design(s.term.design.linear, s.term.design.offset, s.term.design.instruments, m)
    compound = Term(s.term.cand, s.term.theta, design, X, s.term.offset)
    nb, base = model.normal.k, model.fit
    fit = model.normal.extend([compound.block]).fit(model.y - compound.offset, robust_first=nb)
    chi2 = base.rss - fit.rss
    k = X.shape[1] + sum(int(n.theta != o.theta) for n, o in zip(moved, accepted, strict=True))
    ic = chi2 - k * np.log(stack.n)
    trial = Scored(compound, float(chi2), float(ic), fit, fit.beta[nb:], nb)
    test_candidate(stack, basis, trial, model)
    if trial.accepted:
        trial.reason = _under_floor(stack, trial, scores)
    if not trial.accepted:
        return None
    return trial, moved


#: Where the search says what it does, one line at a time (``quadgs analyze --trace``).
Trace = Callable[[str], object] | None


def described(s: Scored) -> str:
    """A candidate's fit and tests as a trace shows them."""
    parts = [f"chi2 {s.chi2_gain:.0f}", f"ic {s.ic_gain:.0f}"]
    if s.wald:
        parts.append(f"Wald {s.wald:.1f}")
    if s.cv_gains.any():
        informative = np.abs(s.cv_gains) > 1.0
        wins = int(np.sum(s.cv_gains[informative] > 0))
        parts.append(f"held-out {float(s.cv_gains.sum()):.1f} ({wins}/{int(informative.sum())})")
    return f"{s.term.cand.label} [{', '.join(parts)}]: {s.reason or 'passes'}"


def _names(terms: Sequence[Term]) -> str:
    return ", ".join(t.cand.label for t in terms) or "nothing"


def forward_select(
    stack: Stack,
    basis: Basis,
    candidates: Sequence[Candidate],
    progress: Callable[[int], object] | None = None,
    trace: Trace = None,
) -> Selection:
    """Stepwise selection with the four tests, judged jointly, then a joint refit.

    Each round fits every remaining candidate on top of the accepted terms and accepts the
    best one that passes every test (or, failing that, one that passes once the accepted
    terms' profiled parameters may move: :func:`_reprofiled`); a clearly better candidate of
    the winner's family replaces it (:func:`_better_of_kind`); then every accepted term is
    tested again given the others and leaves if it fails (:func:`_backward`).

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
    trace : callable, optional
        Called with one line per round (each tested candidate's numbers and verdict, what
        entered) and per step that changes the accepted set (backward, swap, refit).

    Returns
    -------
    Selection
    """
    accepted: list[Term] = []
    scores: list[Scored] = []
    ties: list[list[str]] = []
    rounds: list[list[Scored]] = []
    failed: dict[str, str] = {}
    dropped: dict[str, int] = {}
    margins: dict[tuple[str, str], float] = {}
    # The round in which each accepted label entered (its rivals are read off it).
    entered: dict[str, int] = {}
    held: set[frozenset[str]] = {frozenset()}
    for _ in range(MAX_ROUNDS):
        if len(accepted) >= MAX_EFFECTS:
            break
        model = Base(stack, _nuisance_fixed(stack, accepted))
        scored = []
        for cand in candidates:
            if (
                cand.label not in failed
                and dropped.get(cand.label, 0) < 2
                and not _excluded(cand, accepted)
            ):
                try:
                    scored.append(fit_candidate(stack, basis, cand, model))
                except (ValueError, ArithmeticError, IndexError, np.linalg.LinAlgError) as error:
                    # A recording unlike any seen (an odd flight shape) must cost one
                    # candidate, said in the result, not the whole analysis.
                    failed[cand.label] = f"{type(error).__name__}: {error}"[:200]
            if progress:
                progress(1)
        scored.sort(key=lambda s: -s.ic_gain)
        _prefer_listed_first(basis, scored, margins)
        rounds.append(scored)
        winner = None
        top: list[Scored] = []
        tested: list[Scored] = []
        for s in scored:
            if s.ic_gain < IC_MIN:
                break
            test_candidate(stack, basis, s, model)
            tested.append(s)
            if s.accepted:
                s.reason = _under_floor(stack, s, scores)
            if s.accepted:
                winner = s
                top.append(s)
                break
            # A fit that passed the statistics but is not physical (an inertia off by a
            # factor 2 standing in for an unmodelled moment) leaves its place to the next.
            if not s.reason.startswith(NOT_PHYSICAL):
                top.append(s)
        if trace:
            trace(
                f"round {len(rounds)} on {_names(accepted)}: {len(scored)} fitted, "
                f"{len(tested)} over the information criterion tested: "
                + ("; ".join(described(s) for s in tested) or "none")
            )
        if winner is not None:
            first = winner
            winner = _better_of_kind(basis, winner, top)
            if trace and winner is not first:
                trace(
                    f"  better of its kind: {winner.term.cand.label} instead of "
                    f"{first.term.cand.label} (more in-sample and held-out gain)"
                )
        elif accepted:
            for s in top[:TESTED_PER_ROUND]:
                found = _reprofiled(stack, basis, s, accepted, model, scores)
                if found is not None:
                    winner, accepted = found[0], found[1]
                    winner.term = build_term(stack, basis, winner.term.cand, winner.term.theta)
                    if trace:
                        trace(
                            f"  re-profiled: {described(winner)}, with the accepted terms' "
                            "profiled values moved"
                        )
                    break
        if winner is None:
            for s in scored:
                s.fit.drop_arrays()
            left = _left_once_reprofiled(stack, basis, accepted, scores, ties, held, trace)
            if left is not None:
                accepted, scores, ties = left
                for label in _backward(stack, basis, accepted, scores, ties, trace):
                    dropped[label] = dropped.get(label, 0) + 1
                held.add(_labels(accepted))
                continue
            now = {s.term.cand.label: s.ic_gain for s in scored}
            swap = _swapped(
                stack, basis, accepted, scores, ties, _rivals(rounds, entered), now, held, trace
            )
            if swap is None:
                if trace:
                    trace("  nothing enters and no swap is taken: the search ends")
                break
            accepted, scores, ties = swap
            for label in _backward(stack, basis, accepted, scores, ties, trace):
                dropped[label] = dropped.get(label, 0) + 1
            held.add(_labels(accepted))
            continue
        tie = [
            s.term.cand.label
            for s in scored
            if s is not winner
            and s.term.cand.effect != winner.term.cand.effect
            and s.chi2_gain >= winner.chi2_gain - TIE_CHI2
            and _same_residual(s.term.cand, winner.term.cand)
            and not s.term.cand.implausible(basis, s.term.theta, s.beta, s.se)
            and _shared_column_margin(scored, winner, s, margins) <= TIE_CHI2
        ]
        before = (list(accepted), list(scores), list(ties))
        accepted.append(winner.term)
        scores.append(winner)
        ties.append(tie)
        entered[winner.term.cand.label] = len(rounds) - 1
        if trace:
            trace(
                f"  entered: {winner.term.cand.label}"
                + (f" (cannot be told apart from {', '.join(tie)})" if tie else "")
            )
        # The round's fits are kept for their numbers only (the candidate table, the
        # accepted terms' tests): what they were computed from would hold the round.
        for s in [*scored, winner]:
            s.fit.drop_arrays()
        for label in _backward(stack, basis, accepted, scores, ties, trace):
            dropped[label] = dropped.get(label, 0) + 1
        if _labels(accepted) in held:
            # Back to a set held before (a term in, another out, and back): the search
            # would cycle through it until the rounds run out.
            accepted, scores, ties = before
            if trace:
                trace(f"  back to a set held before: the search ends on {_names(accepted)}")
            break
        held.add(_labels(accepted))
    if len(accepted) > 1:
        accepted, scores, ties = _checked_refit(stack, basis, accepted, scores, ties, trace)
    if trace:
        trace(f"accepted: {_names(accepted)}")
    return Selection(accepted, scores, ties, rounds, failed)


def _reprofiled_without(
    stack: Stack, basis: Basis, others: list[Term], term: Term
) -> list[Term] | None:
    """``others`` with each profiled parameter that reads ``term``'s channels re-profiled
    given the rest of them (``term`` left out), or None when none moves."""
    moved = list(others)
    changed = False
    for j, other in enumerate(others):
        if len(list(other.cand.grid(basis))) < 2 or not _same_residual(other.cand, term.cand):
            continue
        rest = _nuisance_fixed(stack, moved[:j] + moved[j + 1 :])
        new = fit_candidate(stack, basis, other.cand, rest).term
        if new.theta != other.theta:
            moved[j] = new
            changed = True
    return moved if changed else None


def _moved_text(moved: Sequence[Term], others: Sequence[Term]) -> str:
    """The re-profiled values, as a trace names them (``latency at 11``)."""
    return ", ".join(
        f"{new.cand.label} at "
        + "/".join(f"{v:.4g}" for v in np.atleast_1d(np.asarray(new.theta, dtype=float)))
        for new, old in zip(moved, others, strict=True)
        if new.theta != old.theta
    )


def _left_once_reprofiled(
    stack: Stack,
    basis: Basis,
    accepted: list[Term],
    scores: list[Scored],
    ties: list[list[str]],
    held: set[frozenset[str]],
    trace: Trace = None,
) -> tuple[list[Term], list[Scored], list[list[str]]] | None:
    """The accepted set without a term that fails its tests once the others' profiled
    parameters are re-profiled without it, or None.

    :func:`_backward` tests a term on the others as they are, but a profiled value chosen
    with the term in the model (a delay) has bent to share the residual with it: a motor
    lag on all four motors, a delay and a rate scale at once in closed loop, entered ahead
    of a latency and a gyro scale, and the latency was then profiled at half its delay
    beside it (a 12 ms latency read as 6 ms next to a 0.19 s lag), which left the lag a
    gain of thousands on the others as they were. Refitted with the others' profiled values
    free, the term is judged against the best model without it, as :func:`_reprofiled`
    judges an entering one; a set held before is not taken again.
    """
    failing: list[tuple[float, int, list[Term], Scored]] = []
    for i, term in enumerate(accepted):
        others = accepted[:i] + accepted[i + 1 :]
        if _labels(others) in held:
            continue
        moved = _reprofiled_without(stack, basis, others, term)
        if moved is None:
            continue
        s = _tested_alone(stack, basis, term.cand, moved)
        if not s.accepted:
            # Of several that fail, the one whose absence leaves the best model (the
            # criterion's penalty for its parameters counted): beside a motor lag the gyro
            # scale fails too, but without the lag the model is the better one.
            k = max(1, term.X.shape[1]) + term.cand.extra_dof(term.theta)
            rss = Base(stack, _nuisance_fixed(stack, moved)).fit.rss
            failing.append((rss - k * np.log(stack.n), i, moved, s))
    if not failing:
        return None
    _, i, moved, s = min(failing, key=lambda f: (f[0], f[1]))
    if trace:
        others = accepted[:i] + accepted[i + 1 :]
        trace(
            f"  re-profiled without {accepted[i].cand.label} ({_moved_text(moved, others)}): "
            "it leaves; on them " + described(s)
        )
    return moved, scores[:i] + scores[i + 1 :], ties[:i] + ties[i + 1 :]


#: How much more a swap (:func:`_swapped`) must gain than the term it replaces, both fitted
#: on the other accepted terms [information-criterion units, chi-square less ``k ln n``].
SWAP_MARGIN = 25.0
#: Rivals of each accepted term tried in a swap, alone and in pairs (best first).
SWAP_RIVALS = 4


def _labels(terms: Sequence[Term]) -> frozenset[str]:
    return frozenset(t.cand.label for t in terms)


def _entering(
    stack: Stack, basis: Basis, cand: Candidate, model: Base, scores: Sequence[Scored]
) -> Scored:
    """``cand`` fitted on ``model`` and put through the four tests and the floor."""
    s = test_candidate(stack, basis, fit_candidate(stack, basis, cand, model), model)
    if s.accepted:
        s.reason = _under_floor(stack, s, scores)
    s.fit.drop_arrays()
    return s


def _rivals(
    rounds: Sequence[Sequence[Scored]], entered: dict[str, int]
) -> dict[str, list[Candidate]]:
    """Each accepted label's rivals, the candidate whose gain it took most first.

    A rival is a candidate of the round the term entered, above the information
    criterion's floor then, that gained less in the round after (a candidate excluded by
    the term gains nothing): what the term explains in its place. Ranked by the
    chi-square the term took from it, not by its own gain: the round's strongest
    candidates are mostly on other channels (a payload beside a motor lag).
    """
    out = {}
    for label, j in entered.items():
        if j + 1 >= len(rounds):
            continue
        after = {s.term.cand.label: s.chi2_gain for s in rounds[j + 1]}
        taken = [
            (s.chi2_gain - after.get(s.term.cand.label, 0.0), i, s.term.cand)
            for i, s in enumerate(rounds[j])
            if s.ic_gain >= IC_MIN and s.term.cand.label != label
        ]
        out[label] = [c for d, _, c in sorted(taken, key=lambda x: (-x[0], x[1])) if d > 0]
    return out


def _swapped(
    stack: Stack,
    basis: Basis,
    accepted: list[Term],
    scores: list[Scored],
    ties: list[list[str]],
    rivals: dict[str, list[Candidate]],
    now: dict[str, float],
    held: set[frozenset[str]],
    trace: Trace = None,
) -> tuple[list[Term], list[Scored], list[list[str]]] | None:
    """The accepted set with one term replaced by one or two of its rivals, or None.

    Forward selection takes the best candidate of a round for good: a motor lag on all four
    motors (a delay and a rate scale at once in closed loop) can enter just ahead of a
    latency and then leave a gyro scale nothing. When no candidate enters any more, each
    accepted term is refitted on the others, and so is each of its rivals (:func:`_rivals`,
    the first :data:`SWAP_RIVALS`), alone and in pairs of two effects (the second on top of
    the first). A replacement is taken when each of its candidates passes the four tests and
    the floor on the others as if it entered then, it gains :data:`SWAP_MARGIN` more in the
    information criterion than the term it replaces (a pair's second candidate less what it
    gains on the set as it is, ``now``), and it predicts the held-out time blocks better in
    total; the best such replacement over all terms is made. The rivals are fitted on the
    others with their profiled values re-profiled without the term
    (:func:`_reprofiled_without`: a delay profiled beside a motor lag has bent to share its
    residual), and what that re-profiling alone gains is credited to the replacement. Only
    candidates that pass what forward selection demands come in, so a flight without
    effects (nothing accepted) is never touched; a set held before (``held``) is never taken
    again.
    """
    best: tuple[float, int, list[Scored], list[Scored], list[Term]] | None = None
    for i, term in enumerate(accepted):
        others, rest = accepted[:i] + accepted[i + 1 :], scores[:i] + scores[i + 1 :]
        names = _labels(accepted)
        pool = [
            c
            for c in rivals.get(term.cand.label, [])
            if c.label not in names and not _excluded(c, others) and _same_residual(c, term.cand)
        ][:SWAP_RIVALS]
        if not pool:
            continue
        model = Base(stack, _nuisance_fixed(stack, others))
        incumbent = fit_candidate(stack, basis, term.cand, model)
        incumbent.fit.drop_arrays()
        held_out = float(_cv(stack, model, incumbent.term).sum())
        # The rivals come in on the others re-profiled without the term (a delay profiled
        # beside a motor lag has bent to share its residual); what that alone gains, in
        # sample and held out, is credited to the replacement.
        moved = _reprofiled_without(stack, basis, others, term) or others
        shift_ic = shift_cv = 0.0
        if moved is not others:
            bent = model
            model = Base(stack, _nuisance_fixed(stack, moved))
            shift_ic = bent.fit.rss - model.fit.rss
            shift_cv = float((bent.cv_rss(stack) - model.cv_rss(stack)).sum())
        singles = [_entering(stack, basis, c, model, rest) for c in pool]
        options = [[s] for s in singles if s.accepted]
        # Why each pair tried failed: its second's test on the first (the trace says it).
        paired: list[str] = []
        for a, first in enumerate(singles):
            if not first.accepted:
                continue
            on_first = Base(stack, _nuisance_fixed(stack, [*moved, first.term]))
            for c in pool[a + 1 :]:
                if c.effect == first.term.cand.effect or conflicts(c, first.term.cand):
                    continue
                # A pair that keeps the term's own effect (another motor, another variant)
                # is the term plus a newcomer: forward selection has judged that newcomer
                # already (a weak motor 1 came back as motor 3 beside a centre-of-mass offset
                # that together mimic it).
                if term.cand.effect in (c.effect, first.term.cand.effect):
                    continue
                second = _entering(stack, basis, c, on_first, [*rest, first])
                if second.accepted:
                    options.append([first, second])
                else:
                    paired.append(f"{c.label} on {first.term.cand.label}: {second.reason}")
        said = []
        for new in options:
            # A second candidate is credited only with what it gains beyond its gain on the
            # set as it is: a range-finder scale that would enter beside the incumbent too
            # is no evidence against it.
            margin = sum(s.ic_gain for s in new) - incumbent.ic_gain + shift_ic
            margin -= sum(max(now.get(s.term.cand.label, 0.0), 0.0) for s in new[1:])
            gain = sum(float(s.cv_gains.sum()) for s in new) + shift_cv
            after = _labels(others) | {s.term.cand.label for s in new}
            said.append(
                f"{' + '.join(s.term.cand.label for s in new)} margin {margin:.0f}, "
                f"held-out {gain:.0f}" + (" (a set held before)" if after in held else "")
            )
            if (
                margin >= SWAP_MARGIN
                and gain > held_out
                and after not in held
                and (best is None or margin > best[0])
            ):
                best = (margin, i, new, singles, moved)
        if trace:
            refused = [described(s) for s in singles if not s.accepted]
            again = f" re-profiled ({_moved_text(moved, others)})" if moved is not others else ""
            trace(
                f"  swap for {term.cand.label} [ic {incumbent.ic_gain:.0f}, held-out "
                f"{held_out:.0f}] on the others{again}: "
                + ("; ".join(said) or "no rival passes alone")
                + (f"; refused alone: {'; '.join(refused)}" if refused else "")
                + (f"; refused in pairs: {'; '.join(paired)}" if paired else "")
            )
    if best is None:
        return None
    margin, i, new, singles, moved = best
    if trace:
        trace(
            f"  swapped: {accepted[i].cand.label} -> "
            f"{' + '.join(s.term.cand.label for s in new)} (margin {margin:.0f} >= "
            f"{SWAP_MARGIN:.0f})"
        )
    terms = moved + [s.term for s in new]
    tie = [
        s.term.cand.label
        for s in singles
        if s.accepted
        and s.term.cand.effect != new[0].term.cand.effect
        and s.chi2_gain >= new[0].chi2_gain - TIE_CHI2
        and _same_residual(s.term.cand, new[0].term.cand)
    ]
    new_ties = [tie] + [[] for _ in new[1:]]
    return terms, scores[:i] + scores[i + 1 :] + new, ties[:i] + ties[i + 1 :] + new_ties


def try_on_residual(
    stack: Stack,
    basis: Basis,
    candidates: Sequence[Candidate],
    selection: Selection,
    channels: set[str],
    trace: Trace = None,
) -> tuple[Scored | None, dict[str, str]]:
    """Test every candidate that reads one of ``channels`` on what the selection leaves.

    The residual tests flag structure the accepted model leaves on some channels. Before it
    is called unexplained, each candidate of the library that touches those channels (not
    only the few best of a round) is fitted on top of the accepted terms and put through
    the four tests and the floor of :func:`_under_floor`. The best one that passes
    joins the selection (which is refitted jointly). Returns it (or None) and each tried
    candidate's reason.
    """
    accepted = selection.terms
    model = Base(stack, _nuisance_fixed(stack, accepted))
    tried: dict[str, str] = {}
    passing: list[Scored] = []
    for cand in candidates:
        if cand.label in selection.failed or _excluded(cand, accepted):
            continue
        if not _read_by(cand) & channels:
            continue
        scored = test_candidate(stack, basis, fit_candidate(stack, basis, cand, model), model)
        if scored.accepted:
            scored.reason = _under_floor(stack, scored, selection.scores)
        tried[cand.label] = scored.reason or "passes"
        if scored.accepted:
            passing.append(scored)
    if trace:
        trace(
            f"residual structure in {', '.join(sorted(channels))}: tried "
            + ("; ".join(f"{k}: {v}" for k, v in tried.items()) or "nothing")
        )
    if not passing:
        return None, tried
    best = max(passing, key=lambda s: s.ic_gain)
    if trace:
        trace(f"  entered on the residual: {best.term.cand.label}")
    selection.terms.append(best.term)
    selection.scores.append(best)
    selection.ties.append([])
    selection.terms[:], selection.scores[:], selection.ties[:] = _checked_refit(
        stack, basis, selection.terms, selection.scores, selection.ties, trace
    )
    return best, tried


def _nuisance_fixed(stack: Stack, terms: list[Term]) -> list[Term]:
    """The accepted terms with their nuisance columns held at the joint fit (as an offset).

    A later round fits every candidate on top of the accepted terms, many times over its
    profile grid; dozens of nuisance columns would multiply that cost, and with them free
    a later candidate could only gain what they do not already absorb. The joint refit
    frees them again.
    """
    if all(t.design.tested is None for t in terms):
        return terms
    beta = _normal(stack, terms).coefficients(stack.y - _offsets(terms, stack.n))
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
        key = None if t.key is None else (t.key, "tested")
        out.append(
            Term(t.cand, t.theta, t.design, t.X[:, :n], offset, t.theta_se, t.profile, key=key)
        )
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
        # Only its numbers are read again (its tests are the ones it entered with).
        s.fit.drop_arrays()
        terms[i] = s.term
        new_scores[i] = s
    return terms, new_scores


def _checked_refit(
    stack: Stack,
    basis: Basis,
    terms: list[Term],
    scores: list[Scored],
    ties: list[list[str]],
    trace: Trace = None,
) -> tuple[list[Term], list[Scored], list[list[str]]]:
    """The joint refit, with every term's physical check made again on its result.

    Re-profiled given all the others, a term can run to a size no vehicle shows (an inertia
    99.8 % low carrying a moment that another term had carried before the refit moved it):
    the weakest such term leaves and the rest are refitted, until every one is physical.
    """
    terms, scores, ties = list(terms), list(scores), list(ties)
    while True:
        terms, scores = _joint_refit(stack, basis, terms, scores)
        bad = [
            i
            for i, (t, s) in enumerate(zip(terms, scores, strict=True))
            if t.cand.implausible(basis, t.theta, s.beta, _plain_se(s))
        ]
        if not bad or len(terms) == 1:
            return terms, scores, ties
        worst = min(bad, key=lambda i: scores[i].chi2_gain)
        if trace:
            t, s = terms[worst], scores[worst]
            why = t.cand.implausible(basis, t.theta, s.beta, _plain_se(s))
            trace(f"  joint refit: {t.cand.label} leaves, not physical on the joint fit: {why}")
        del terms[worst], scores[worst], ties[worst]


def _plain_se(s: Scored) -> np.ndarray:
    """Standard errors of ``s.beta`` from the plain covariance (a refit keeps no robust one)."""
    return np.sqrt(np.maximum(np.diag(s.fit.cov)[s.first :], 0.0))


def final_fit(stack: Stack, terms: Sequence[Term]) -> LinearFit:
    """The joint least-squares fit of all accepted terms."""
    return _normal(stack, terms).fit(stack.y - _offsets(terms, stack.n))
