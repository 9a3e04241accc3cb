"""What the selection computes once and reuses must equal what a fresh computation gives.

A round fits every candidate on the same accepted terms (:class:`select.Base`): their fit,
their normal matrix (reused by candidates that only move an offset, a delay or a motor time
constant) and their held-out residuals per block. These tests compare each reused product
with the plain least squares it stands for, on one short simulated flight, after the same
Base has served other candidates first (a cache filled by one must not answer for another).
"""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.analyzer.fit import (
    CV_BLOCKS,
    HAC_LAG,
    Block,
    Normal,
    Products,
    Stack,
    heldout_predict,
    solve,
)
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import library
from quadgs.analyzer.scenarios import commands_for
from quadgs.analyzer.select import Base, _cv, build_term, fit_candidate, nuisance_mask
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate

DURATION_S = 30.0


def _schedule(t: float) -> tuple[float, float, float]:
    """A 0.5 m hover with a roll doublet every 6 s, landed from 26 s."""
    if t < 2.0 or t >= 26.0:
        return 0.0, 0.0, 0.0
    phase = (t - 2.0) % 6.0
    roll = np.radians(8.0) * (1.0 if 3 <= phase < 4 else (-1.0 if 4 <= phase < 5 else 0.0))
    return float(roll), 0.0, 0.5


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    """The flight's basis, stack and candidates by label (a delay and a heavier vehicle)."""
    path = tmp_path_factory.mktemp("reuse") / "flight.csv"
    effects = parse_effects(["latency:s=0.02", "mass:delta_kg=0.06"])
    simulate(
        commands_for(_schedule, DURATION_S), DURATION_S, seed=11, effects=effects
    ).write_recording(path)
    basis = Basis(load_flight(path))
    stack = Stack(basis.channels)
    return basis, stack, {c.label: c for c in library()}


def _fresh_cv(stack: Stack, accepted, term) -> np.ndarray:
    """The held-out gains from scratch: both models built and fitted for this candidate."""
    X0 = np.column_stack([t.X for t in accepted])
    y0 = stack.y - sum(t.offset for t in accepted)
    nuis0, nuis_t = nuisance_mask(accepted), nuisance_mask([term])
    gains = np.zeros(CV_BLOCKS)
    for b in range(CV_BLOCKS):
        train = stack.block != b
        Xb = np.column_stack([X0, term.X[:, nuis_t]])
        nb = np.concatenate([nuis0, np.ones(int(nuis_t.sum()), bool)])
        e0 = heldout_predict(y0, Xb, train, nb)
        X1 = np.column_stack([X0, term.X])
        e1 = heldout_predict(y0 - term.offset, X1, train, np.concatenate([nuis0, nuis_t]))
        gains[b] = e0 @ e0 - e1 @ e1
    return gains


def test_one_round_model_serves_each_candidate_as_a_fresh_fit_would(system):
    basis, stack, cands = system
    accepted = [build_term(stack, basis, cands["mass"], None)]
    model = Base(stack, accepted)
    base_rss = float(np.sum((model.y - model.X @ _lstsq(model.X, model.y)) ** 2))
    # A candidate with nuisance columns of its own first, then offset-only ones (which
    # reuse the accepted columns' normal matrix and held-out fits) and a linear one.
    order = ["blade_flapping", "latency", "motor_lag (motor 2)", "battery_sag (time)"]
    for label in order:
        scored = fit_candidate(stack, basis, cands[label], model)
        term = scored.term
        X = np.column_stack([model.X, term.X])
        y = model.y - term.offset
        rss = float(np.sum((y - X @ _lstsq(X, y)) ** 2))
        assert scored.chi2_gain == pytest.approx(base_rss - rss, rel=1e-6), label
        np.testing.assert_allclose(
            _cv(stack, model, term), _fresh_cv(stack, accepted, term), rtol=1e-9, err_msg=label
        )


def _lstsq(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.linalg.lstsq(X, y, rcond=None)[0]


def test_an_offset_profile_is_fitted_at_each_value_not_at_the_first(system):
    # Latency changes only an offset: every grid value shares one normal matrix, but each
    # value's residual is its own (the profile has a minimum near the flight's 20 ms).
    basis, stack, cands = system
    model = Base(stack, [build_term(stack, basis, cands["mass"], None)])
    scored = fit_candidate(stack, basis, cands["latency"], model)
    for delay_ms, rss in scored.term.profile:
        off = build_term(stack, basis, cands["latency"], int(delay_ms)).offset
        beta = _lstsq(model.X, model.y - off)
        expected = float(np.sum((model.y - off - model.X @ beta) ** 2))
        assert rss == pytest.approx(expected, rel=1e-9), delay_ms
    assert 14 <= float(scored.term.theta) <= 26  # type: ignore[arg-type]


def test_a_normal_matrix_fits_each_data_vector_as_solve_does(system):
    _, stack, _ = system
    rng = np.random.default_rng(3)
    X = rng.standard_normal((stack.n, 3))
    mask = stack.block != 2
    normal, masked = Normal(X), Normal(X, mask)
    for _ in range(3):
        y = rng.standard_normal(stack.n)
        for got, want in ((normal.fit(y), solve(y, X)), (masked.fit(y), solve(y, X, mask))):
            assert got.rss == want.rss
            np.testing.assert_array_equal(got.beta, want.beta)
            np.testing.assert_array_equal(got.cov_hac, want.cov_hac)


def test_a_fit_that_let_go_of_its_arrays_refuses_its_robust_covariance(system):
    _, stack, _ = system
    X = np.random.default_rng(4).standard_normal((stack.n, 2))
    kept, dropped = solve(stack.y, X), solve(stack.y, X)
    first = kept.cov_hac
    dropped.drop_arrays()
    with pytest.raises(RuntimeError, match="dropped"):
        _ = dropped.cov_hac
    kept.drop_arrays()
    np.testing.assert_array_equal(kept.cov_hac, first)


def _newey_west(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares and its Newey-West covariance, lag by lag from their definition."""
    beta = _lstsq(X, y)
    u = X * (y - X @ beta)[:, None]
    s = u.T @ u
    for lag in range(1, HAC_LAG + 1):
        g = u[lag:].T @ u[:-lag]
        s += (1.0 - lag / (HAC_LAG + 1.0)) * (g + g.T)
    inv = np.linalg.inv(X.T @ X)
    return beta, y - X @ beta, inv @ s @ inv


def test_kept_block_products_give_the_fit_of_the_stacked_columns(system):
    # Products are kept by block name and row set: a block seen with other partners and on
    # other rows first must still give, extended, what the columns side by side give.
    _, stack, _ = system
    rng = np.random.default_rng(5)
    a, b, c = (
        Block(name, rng.standard_normal((stack.n, k))) for name, k in (("a", 3), ("b", 2), ("c", 4))
    )
    y = rng.standard_normal(stack.n) + a.X[:, 0] - 0.5 * c.X[:, 1]
    products = Products(stack.block)
    for rows in (None, ("train", 1), ("test", 1), ("train", 3)):
        mask = products.mask(rows)
        Normal([a, c], products=products, rows=rows).fit(y)
        got = Normal([a], products=products, rows=rows).extend([b, c]).fit(y, robust_first=3)
        X = np.column_stack([a.X, b.X, c.X])
        beta, resid, cov = _newey_west(
            X if mask is None else X[mask], y if mask is None else y[mask]
        )
        assert got.rss == pytest.approx(float(resid @ resid), rel=1e-12), rows
        np.testing.assert_allclose(got.beta, beta, rtol=1e-9, atol=1e-12)
        # The robust covariance of the extension's own coefficients is that block of the
        # whole one.
        np.testing.assert_allclose(got.cov_hac, cov[3:, 3:], rtol=1e-9, atol=1e-15)


def test_a_candidates_robust_covariance_is_its_block_of_the_full_fit(system):
    basis, stack, cands = system
    model = Base(stack, [build_term(stack, basis, cands["mass"], None)])
    scored = fit_candidate(stack, basis, cands["battery_sag (time)"], model)
    term = scored.term
    beta, _, cov = _newey_west(np.column_stack([model.X, term.X]), model.y - term.offset)
    nb = model.X.shape[1]
    np.testing.assert_allclose(scored.beta, beta[nb:], rtol=1e-9)
    np.testing.assert_allclose(scored.cov_hac, cov[nb:, nb:], rtol=1e-9)
