"""The forward orthogonal deviation behind the analyzer's instrumental variables."""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.analyzer.fit import forward_deviation_adjoint, project
from quadgs.analyzer.model import Channel


def _channel(order: int, seed: int = 0) -> Channel:
    rng = np.random.default_rng(seed)
    n = 240
    seg = np.repeat(np.arange(4), 60)
    t_s = np.arange(n) * 0.04
    w = rng.uniform(0.5, 2.0, n)
    return Channel("z", "m", np.arange(n), t_s, rng.normal(size=n), w, seg, order)


@pytest.mark.parametrize("order", [0, 1])
def test_the_adjoint_lies_in_the_projections_range(order):
    ch = _channel(order)
    z = np.random.default_rng(1).normal(size=ch.n)
    col = forward_deviation_adjoint(ch, z)
    # The Stack's nuisance removal leaves it unchanged: no segment mean (or slope) to take.
    np.testing.assert_allclose(project(ch, col) * ch.w, col * ch.w, atol=1e-9)
    # ... and it is z carried through orthonormal rows, not nothing: F F' = I keeps the norm
    # of z on the rows that exist (the last order + 1 samples of a segment carry none).
    on_rows = z.reshape(4, 60)[:, : 60 - (order + 1)]
    assert float(np.sum((col * ch.w) ** 2)) == pytest.approx(float(np.sum(on_rows**2)), rel=1e-9)


@pytest.mark.parametrize("order", [0, 1])
def test_an_instrument_meets_only_the_noise_of_its_own_and_later_samples(order):
    """<adjoint(z), processed e_j> is a sum of z_k over rows k <= j: noise at sample j
    reaches no instrument value from a later sample, which may have seen it."""
    ch = _channel(order)
    j = 100  # inside the second segment (rows 60..119)
    e = np.zeros(ch.n)
    e[j] = 1.0
    processed = project(ch, e) * ch.w
    weights = np.zeros(ch.n)
    for k in range(ch.n):
        z = np.zeros(ch.n)
        z[k] = 1.0
        weights[k] = float(forward_deviation_adjoint(ch, z) * ch.w @ processed)
    np.testing.assert_allclose(weights[:60], 0.0, atol=1e-12)
    np.testing.assert_allclose(weights[j + 1 :], 0.0, atol=1e-12)
    # The instruments of its own and earlier rows of the segment do meet it.
    assert np.all(np.abs(weights[60 : j + 1]) > 1e-6), weights[60 : j + 1]
    # ... while the plain projection spreads it over the whole segment.
    assert np.count_nonzero(np.abs(processed) > 1e-12) == 60


@pytest.mark.parametrize("order", [0, 1])
def test_the_forward_deviation_keeps_the_projections_chi_square(order):
    """Its rows are orthonormal and span the projection's range: ||F v|| = ||P v||."""
    ch = _channel(order)
    v = np.random.default_rng(2).normal(size=ch.n)
    rows = np.stack([forward_deviation_adjoint(ch, np.eye(ch.n)[k]) * ch.w for k in range(ch.n)])
    fv = rows @ (ch.w * v)
    pv = project(ch, v) * ch.w
    assert float(fv @ fv) == pytest.approx(float(pv @ pv), rel=1e-9)
