"""Weighted, prewhitened least squares over the stacked channels, with the tests of selection.

Each channel's samples go through the same linear steps, for the data and for every
regressor: weight (inverse noise scale), removal of the per-segment nuisance polynomial
(the free start values of the level form; a causal random-walk level on the x and y
accelerometers), scaling by the channel's noise level and an AR(2)
prewhitening filter, both estimated once from the nominal residual. After that a residual is
about N(0, 1) white on every channel, so chi-square differences are log-likelihood ratios.

Instrumental variables (two-stage least squares) for regressors that the sensor noise drives
through the controller: removing a segment's nuisance fitted on the whole segment makes every
sample's residual depend on the segment's later noise, which such a regressor has seen (the
Nickell bias of fixed effects with feedback), and so do instruments lagged by any amount. The
cure is the forward orthogonal deviation (backward recursive residuals): the same nuisance
removed with orthonormal rows that each use only the sample and later ones. Its chi-square
equals the projection's (its rows span the same space), and its adjoint maps an instrument
built from data before each sample into the Stack's space, where it stays uncorrelated with
the processed noise.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import convolve1d
from scipy.signal import lfilter

from quadgs.analyzer.model import Channel

#: Time blocks of the blocked cross-validation.
CV_BLOCKS = 5
#: Newey-West lag (samples) of the robust covariance.
HAC_LAG = 12


#: Initial variance of a random-walk level, relative to the white noise (about diffuse).
LEVEL_PRIOR = 100.0
#: Samples after which a level filter's gain is taken as steady.
LEVEL_TRANSIENT = 1500


def _level_gains(ratio: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Kalman gains and innovation scales of a local-level model for the first n samples."""
    gain, scale = np.empty(n), np.empty(n)
    P = LEVEL_PRIOR
    for k in range(n):
        S = P + 1.0
        gain[k], scale[k] = P / S, 1.0 / np.sqrt(S)
        P = P * (1.0 - gain[k]) + ratio
    return gain, scale


def level_innovations(ch: Channel, v: np.ndarray) -> np.ndarray:
    """Standardised innovations of ``v`` under a random-walk level per segment.

    The level at k is estimated from samples before k only, so a regressor that depends on
    earlier noise through the closed loop stays uncorrelated with the sample's own noise.
    """
    out = np.zeros(len(v))
    n_max = min(int(np.bincount(ch.seg).max()) if len(v) else 0, LEVEL_TRANSIENT)
    gain, scale = _level_gains(ch.level_ratio, n_max)
    for s in np.unique(ch.seg):
        idx = np.flatnonzero(ch.seg == s)
        x = v[idx]
        m = min(len(x), n_max)
        level = 0.0
        nu = np.empty(len(x))
        for k in range(m):
            nu[k] = (x[k] - level) * scale[k]
            level += gain[k] * (x[k] - level)
        if len(x) > m:
            # Steady state: level_k = a level_{k-1} + K x_k, the innovation x_k - level_{k-1}.
            K = gain[-1]
            a = 1.0 - K
            lev, _ = lfilter([K], [1.0, -a], x[m:], zi=[a * level])
            prev = np.concatenate([[level], lev[:-1]])
            nu[m:] = (x[m:] - prev) * scale[-1]
        out[idx] = nu
    return out


def project(ch: Channel, v: np.ndarray) -> np.ndarray:
    """Remove the per-segment nuisance from ``v`` (channel samples): the weighted polynomial,
    or for a channel with a random-walk level its standardised innovations (unweighted)."""
    if ch.level_ratio > 0:
        return level_innovations(ch, v)
    if ch.order < 0:
        return v.copy()
    seg = ch.seg
    nseg = int(seg.max()) + 1 if len(seg) else 0
    w2 = ch.w**2
    s0 = np.bincount(seg, w2, nseg)
    sv = np.bincount(seg, w2 * v, nseg)
    if ch.order == 0:
        return v - (sv / s0)[seg]
    tm = np.bincount(seg, w2 * ch.t_s, nseg) / s0
    tau = ch.t_s - tm[seg]
    s2 = np.bincount(seg, w2 * tau**2, nseg)
    stv = np.bincount(seg, w2 * tau * v, nseg)
    slope = np.where(s2 > 0, stv / np.where(s2 > 0, s2, 1.0), 0.0)
    return v - (sv / s0)[seg] - slope[seg] * tau


def forward_deviation_adjoint(ch: Channel, z: np.ndarray) -> np.ndarray:
    """A raw column whose processed form is the forward orthogonal deviations' adjoint of ``z``.

    Per segment, in weighted coordinates (``w v``, nuisance ``w t^j``), row k of the forward
    deviation F is the sample's residual from the nuisance fitted on the samples after it,
    scaled to unit variance; F F' = I and F' F is :func:`project`'s projection. The returned
    column c has ``w c = F' z`` (z_k on row k; the last ``order + 1`` samples of a segment
    carry no row), so ``project`` leaves it unchanged and its dot product with a processed
    vector v is ``z . F (w v)``: a sum over rows of z_k times a combination of samples k and
    later. An instrument z_k built from data before sample k is thus uncorrelated with the
    processed white noise.

    Parameters
    ----------
    ch : Channel
        The channel (its segments, times, weights and nuisance order).
    z : numpy.ndarray
        The instrument at the channel's samples [any unit].

    Returns
    -------
    numpy.ndarray
        The raw column [unit of z / unit of w].
    """
    out = np.zeros(ch.n)
    if ch.order < 0:
        out[:] = z
        return out
    p = ch.order + 1
    order = np.argsort(ch.seg, kind="stable")
    starts = np.flatnonzero(np.diff(np.concatenate([[-1], ch.seg[order]])))
    for a, b in zip(starts, [*starts[1:], len(order)], strict=True):
        idx = order[a:b]
        if len(idx) <= p:
            continue
        w = ch.w[idx]
        tau = ch.t_s[idx] - ch.t_s[idx].mean()
        nuis = np.stack([w * tau**j for j in range(p)], axis=1)
        outer = nuis[:, :, None] * nuis[:, None, :]
        # later[k] = sum over samples after k of n n'.
        later = np.cumsum(outer[::-1], axis=0)[::-1]
        later = np.concatenate([later[1:], np.zeros((1, p, p))])
        rows = len(idx) - p
        inv = np.linalg.inv(later[:rows])
        gain = np.einsum("kij,kj->ki", inv, nuis[:rows])
        norm = np.sqrt(1.0 + np.einsum("ki,ki->k", nuis[:rows], gain))
        zk = z[idx][:rows] / norm
        # Column i of F' z: z_i / norm_i on its own row, minus what rows k < i took from i.
        taken = np.concatenate([np.zeros((1, p)), np.cumsum(zk[:, None] * gain, axis=0)])
        taken = np.concatenate([taken[:rows], np.repeat(taken[rows:], p, axis=0)])
        col = -np.einsum("ij,ij->i", nuis, taken)
        col[:rows] += zk
        out[idx] = col / w
    return out


def two_stage(X: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """The first stage of two-stage least squares: each column of X projected on Z's span.

    A regression on the returned columns gives the instrumental-variable coefficients of X,
    and under no effect its chi-square and t statistics are those of the instruments, whose
    noise is the processed noise of the channel and uncorrelated with them.
    """
    pi, *_ = np.linalg.lstsq(Z, X, rcond=None)
    return Z @ pi


@dataclass
class ChannelPrep:
    """The fixed linear steps of one channel: noise scale and whitening filter."""

    channel: Channel
    sigma: float
    ar: np.ndarray

    def apply(self, v: np.ndarray) -> np.ndarray:
        """Weight, project, scale and whiten a vector of this channel's samples."""
        x = project(self.channel, v) * self.channel.w / self.sigma
        return lfilter(np.concatenate([[1.0], -self.ar]), [1.0], x)


def _robust_sigma(x: np.ndarray, floor: float = 0.0) -> float:
    if len(x) < 10:
        return max(float(np.std(x)), floor) or 1.0
    mad = float(1.4826 * np.median(np.abs(x - np.median(x))))
    if mad <= floor:
        # A quantised channel (most samples on one count): the MAD says nothing.
        return max(float(np.std(x)), floor) or 1.0
    return mad


#: Degree of the per-segment polynomial taken out of the height channel's nominal residual
#: before its AR(2) whitening filter is estimated.
AR_DETREND_DEGREE = 2


def _detrended(ch: Channel, e: np.ndarray) -> np.ndarray:
    """``e`` less a polynomial of degree :data:`AR_DETREND_DEGREE` fitted per segment, for a
    channel whose nuisance is a start value and rate (the height); others as they are.

    The whitening filter is meant for the noise. In the height the thrust effects (a
    payload, a sagging pack, the ground effect) are slow accelerations, a near-quadratic
    per 2 s segment: estimated on the residual with them, the filter came out near a double
    unit root (1.44, -0.47 on a 50 g payload; 0.0 on a nominal flight) and whitened their
    evidence away. In the rate channels the same filter also absorbs the slow shape errors
    of the moment candidates (the ground effect's tilt error), which a white residual there
    read as a latency or an inertia beside a ground effect of k = 2.
    """
    out = e.copy()
    if ch.order < 1 or ch.level_ratio > 0:
        return out
    for s in np.unique(ch.seg):
        idx = np.flatnonzero(ch.seg == s)
        if len(idx) <= 2 * (AR_DETREND_DEGREE + 1):
            continue
        tau = ch.t_s[idx] - ch.t_s[idx].mean()
        tau = tau / max(float(np.abs(tau).max()), 1e-9)
        V = np.vander(tau, AR_DETREND_DEGREE + 1)
        coef, *_ = np.linalg.lstsq(V, e[idx], rcond=None)
        out[idx] = e[idx] - V @ coef
    return out


def prepare_channel(ch: Channel, residual: np.ndarray | None = None) -> ChannelPrep:
    """Noise scale and AR(2) whitening from the channel's nominal residual, or from
    ``residual`` (the same samples with a fitted model's part taken out) when given."""
    e = _detrended(ch, project(ch, ch.y if residual is None else residual) * ch.w)
    s = _robust_sigma(e, ch.sigma_floor)
    u = e / s
    ar = np.zeros(2)
    if len(u) > 200 and ch.whiten:
        u = np.clip(u, -5, 5)
        r = np.array([np.dot(u[: len(u) - k], u[k:]) / len(u) for k in range(3)])
        toeplitz = np.array([[r[0], r[1]], [r[1], r[0]]])
        if r[0] > 0 and abs(np.linalg.det(toeplitz)) > 1e-9 * r[0] ** 2:
            ar = np.linalg.solve(toeplitz, r[1:3])
    prep = ChannelPrep(ch, 1.0, ar)
    white = lfilter(np.concatenate([[1.0], -ar]), [1.0], e)
    prep.sigma = _robust_sigma(white, ch.sigma_floor)
    return prep


class Stack:
    """The channels stacked into one regression.

    Parameters
    ----------
    channels : mapping of str to Channel
        The channels to use.
    residuals : mapping of str to array, optional
        Per channel, the samples with a fitted model's part taken out: the noise scale and
        whitening are estimated from these instead of the nominal residual.
    """

    def __init__(
        self,
        channels: Mapping[str, Channel],
        residuals: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        residuals = residuals or {}
        self.preps = {
            name: prepare_channel(ch, residuals.get(name))
            for name, ch in channels.items()
            if ch.n > 20
        }
        self.names = list(self.preps)
        self.offsets: dict[str, slice] = {}
        start = 0
        for name in self.names:
            n = self.preps[name].channel.n
            self.offsets[name] = slice(start, start + n)
            start += n
        self.n = start
        self.y = self.vector({name: self.preps[name].channel.y for name in self.names})
        t = np.concatenate([self.preps[n].channel.t_s for n in self.names])
        self.t_s = t
        own = np.concatenate(
            [
                np.full(self.preps[n].channel.n, self.preps[n].channel.own_cv_blocks)
                for n in self.names
            ]
        )
        edges = np.quantile(t[~own], np.linspace(0, 1, CV_BLOCKS + 1))
        self.block = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, CV_BLOCKS - 1)
        for name in self.names:
            ch = self.preps[name].channel
            if ch.own_cv_blocks:
                # Contiguous pieces of the channel's own span (a replication within it).
                piece = np.arange(ch.n) * CV_BLOCKS // ch.n
                self.block[self.offsets[name]] = piece
        #: The column blocks' products, kept for every fit of this stack.
        self.products = Products(self.block)
        self.channel_index = np.concatenate(
            [np.full(self.preps[n].channel.n, i) for i, n in enumerate(self.names)]
        )

    def vector(self, columns: Mapping[str, np.ndarray]) -> np.ndarray:
        """Stack per-channel raw columns (missing channels are zero) after the fixed steps."""
        out = np.zeros(self.n)
        for name, v in columns.items():
            if name in self.preps:
                out[self.offsets[name]] = self.preps[name].apply(np.asarray(v, dtype=float))
        return out

    def unwhitened(self, columns: Mapping[str, np.ndarray]) -> np.ndarray:
        """Stack per-channel raw columns with the nuisance removed and each channel in units
        of its noise scale, but not prewhitened: a shape in the channel's own time course.

        The AR(2) filter decides how much evidence a slow shape carries, and it is
        re-estimated from the accepted model's residual; a comparison of two effects' sizes
        made here does not move with it.
        """
        out = np.zeros(self.n)
        for name, v in columns.items():
            if name in self.preps:
                prep = self.preps[name]
                ch = prep.channel
                out[self.offsets[name]] = (
                    project(ch, np.asarray(v, dtype=float)) * ch.w / prep.sigma
                )
        return out

    def instrument_vector(self, columns: Mapping[str, np.ndarray]) -> np.ndarray:
        """Stack per-channel instruments (values at each sample built from earlier data)
        through :func:`forward_deviation_adjoint` and the fixed steps."""
        return self.vector(
            {
                name: forward_deviation_adjoint(self.preps[name].channel, np.asarray(z, float))
                for name, z in columns.items()
                if name in self.preps
            }
        )


class LinearFit:
    """A least-squares fit of the stacked system.

    The robust (Newey-West) covariance ``cov_hac`` is computed on first use: the selection
    fits every candidate over its grid each round and reads it for a few of them only.
    ``robust`` computes it (None: the plain covariance serves). It may cover only the
    coefficients from ``robust_first`` on (a candidate's own, beside the accepted terms').
    """

    def __init__(
        self,
        beta: np.ndarray,
        rss: float,
        cov: np.ndarray,
        robust: Callable[[], np.ndarray] | None = None,
    ) -> None:
        self.beta = beta
        self.rss = rss
        self.cov = cov
        self._robust = robust
        self._cov_hac: np.ndarray | None = None if robust is not None else cov
        #: Index of the first coefficient ``cov_hac`` covers.
        self.robust_first = 0

    @property
    def cov_hac(self) -> np.ndarray:
        """The robust covariance of ``beta[robust_first:]`` (the plain one for a fit made
        without it)."""
        if self._cov_hac is None:
            if self._robust is None:
                raise RuntimeError("the fit's arrays were dropped before its robust covariance")
            self._cov_hac = self._robust()
            self._robust = None
        return self._cov_hac

    @property
    def robust_available(self) -> bool:
        """Whether ``cov_hac`` can still be read (computed, or computable: not dropped)."""
        return self._cov_hac is not None or self._robust is not None

    def defer_robust(self, robust: Callable[[], np.ndarray], first: int = 0) -> None:
        """Compute the robust covariance of ``beta[first:]`` with ``robust`` when it is asked
        for (a refit from columns the caller keeps anyway, so this fit holds no sample-sized
        array for it)."""
        self._robust, self._cov_hac, self.robust_first = robust, None, first

    def drop_arrays(self) -> None:
        """Let go of the sample-sized arrays (what the robust covariance would be computed
        from, if it never was) once only the fit's numbers are read again."""
        self._robust = None


@dataclass(frozen=True)
class Block:
    """Columns of the stacked system, named so that their products can be kept.

    ``key`` names what the columns are (a candidate at one nonlinear value, say), the same
    key always the same columns of one :class:`Stack`; None: columns made for one fit,
    whose products are not kept.
    """

    key: Hashable | None
    X: np.ndarray


#: Rows of the stacked system: None (all), ``("train", b)`` (all but time block b) or
#: ``("test", b)`` (block b alone).
Rows = tuple[str, int] | None


class Products:
    """The cross products of named column blocks on each set of rows, computed once.

    A search fits the same few hundred blocks (the candidates at their grid values, the
    accepted terms) in many combinations: each round's candidates on top of the accepted
    terms, the backward step's and the swap step's refits, the held-out fits per time
    block. The normal matrix of a combination is assembled from its blocks' pairwise
    products, so each pair is multiplied once over the samples; a fit then costs a pass
    over its columns, not over their outer products.

    Parameters
    ----------
    block : numpy.ndarray
        The time block of each row (:attr:`Stack.block`).
    """

    def __init__(self, block: np.ndarray) -> None:
        self._block = block
        self._masks: dict[Rows, np.ndarray] = {}
        self._runs: dict[Rows, list[slice]] = {}
        self._kept: dict[tuple[Hashable, Hashable, Rows], np.ndarray] = {}

    def runs(self, rows: Rows) -> list[slice]:
        """``rows`` as runs of consecutive rows, in order (a time block is one run per
        channel): columns are read on them as views, not copies."""
        if rows not in self._runs:
            mask = self.mask(rows)
            assert mask is not None
            edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
            self._runs[rows] = [
                slice(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)
            ]
        return self._runs[rows]

    def mask(self, rows: Rows) -> np.ndarray | None:
        """The boolean row mask of ``rows`` (None: all rows)."""
        if rows is None:
            return None
        if rows not in self._masks:
            kind, b = rows
            self._masks[rows] = self._block != b if kind == "train" else self._block == b
        return self._masks[rows]

    def of(self, a: Block, b: Block, rows: Rows, mask: np.ndarray | None) -> np.ndarray:
        """``a.X' b.X`` over ``rows`` (whose mask is ``mask``), kept when both are named."""
        if a.key is not None and b.key is not None:
            if (a.key, b.key, rows) in self._kept:
                return self._kept[(a.key, b.key, rows)]
            if (b.key, a.key, rows) in self._kept:
                return self._kept[(b.key, a.key, rows)].T
        if mask is None:
            p = a.X.T @ b.X
        elif a.X.shape[1] >= b.X.shape[1]:
            # Only the narrower block is copied onto the rows (a spline nuisance is wide).
            p = a.X.T @ (b.X * mask[:, None])
        else:
            p = (a.X * mask[:, None]).T @ b.X
        if a.key is not None and b.key is not None:
            self._kept[(a.key, b.key, rows)] = p
        return p


class Normal:
    """The part of :func:`solve` that depends on the columns alone, kept for many data.

    The selection fits the same columns to many data vectors: a delay or a motor time
    constant profiled over its grid changes only a fixed offset, and every candidate of a
    round is fitted on top of the same accepted columns. The column scales and the inverse
    normal matrix are the same for all of them; :meth:`fit` does what :func:`solve` does
    with them, so its results are the same to the bit. The columns may come as named blocks
    whose products ``products`` keeps (:class:`Products`); :meth:`extend` adds columns to
    a normal matrix without multiplying the ones it has again.

    Parameters
    ----------
    X : numpy.ndarray or sequence of Block
        ``(n, k)`` the columns, or the blocks they are made of, side by side.
    mask : numpy.ndarray, optional
        The rows to use (with ``products``: ``rows`` says which).
    products : Products, optional
        Where the blocks' products are kept.
    rows : Rows, optional
        With ``products``: the rows to use.
    """

    def __init__(
        self,
        X: np.ndarray | Sequence[Block],
        mask: np.ndarray | None = None,
        products: Products | None = None,
        rows: Rows = None,
    ) -> None:
        blocks = [Block(None, X)] if isinstance(X, np.ndarray) else list(X)
        self.blocks = [b for b in blocks if b.X.shape[1]]
        # Without a shared store the products live as long as this matrix and its
        # extensions, which all use the same rows.
        self.products = products if products is not None else Products(np.zeros(0, int))
        self.rows = rows
        self.mask = mask if products is None else products.mask(rows)
        widths = [b.X.shape[1] for b in self.blocks]
        self.k = int(sum(widths))
        self._edges = np.concatenate([[0], np.cumsum(widths)]).astype(int)
        if self.k == 0:
            return
        self.gram = self._assembled()
        self.scale = np.sqrt(np.maximum(np.diag(self.gram), 1e-300))
        self.inv = np.linalg.pinv(self.gram / np.outer(self.scale, self.scale))

    def _assembled(self, known: np.ndarray | None = None) -> np.ndarray:
        """The normal matrix from the blocks' products (its leading ``known`` part given)."""
        k0 = 0 if known is None else known.shape[0]
        gram = np.empty((self.k, self.k))
        if known is not None:
            gram[:k0, :k0] = known
        e = self._edges
        for i, a in enumerate(self.blocks):
            for j in range(i, len(self.blocks)):
                if e[j + 1] <= k0:
                    continue
                p = self.products.of(a, self.blocks[j], self.rows, self.mask)
                gram[e[i] : e[i + 1], e[j] : e[j + 1]] = p
                gram[e[j] : e[j + 1], e[i] : e[i + 1]] = p.T
        return gram

    def extend(self, blocks: Sequence[Block]) -> Normal:
        """This normal matrix with ``blocks`` after its columns (same rows and products)."""
        new = [b for b in blocks if b.X.shape[1]]
        if not new:
            return self
        out = Normal.__new__(Normal)
        out.blocks = self.blocks + new
        out.products, out.rows, out.mask = self.products, self.rows, self.mask
        widths = [b.X.shape[1] for b in out.blocks]
        out.k = int(sum(widths))
        out._edges = np.concatenate([[0], np.cumsum(widths)]).astype(int)
        out.gram = out._assembled(self.gram if self.k else None)
        out.scale = np.sqrt(np.maximum(np.diag(out.gram), 1e-300))
        out.inv = np.linalg.pinv(out.gram / np.outer(out.scale, out.scale))
        return out

    def predict(self, beta: np.ndarray, rows: slice = slice(None)) -> np.ndarray:
        """The columns times ``beta``, on all rows (or the run ``rows``)."""
        e = self._edges
        out = self.blocks[0].X[rows] @ beta[: e[1]]
        for i, b in enumerate(self.blocks[1:], 1):
            out += b.X[rows] @ beta[e[i] : e[i + 1]]
        return out

    def held_out_prediction(self, beta: np.ndarray) -> np.ndarray | None:
        """The columns times ``beta`` on the time block a ``("train", b)`` matrix leaves
        out, read on its runs (None for other rows)."""
        if self.rows is None or self.rows[0] != "train":
            return None
        runs = self.products.runs(("test", self.rows[1]))
        return np.concatenate([self.predict(beta, r) for r in runs])

    def columns_on(self, which: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The columns flagged in ``which`` (boolean, one per column) on the rows ``rows``."""
        e = self._edges
        parts = [b.X[rows][:, which[e[i] : e[i + 1]]] for i, b in enumerate(self.blocks)]
        return np.column_stack(parts)

    def coefficients(self, y: np.ndarray) -> np.ndarray:
        """The least-squares coefficients of ``y`` (all rows; the mask is applied here)."""
        return self._solved(y)[0]

    def _solved(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The coefficients of ``y`` and the columns' products with it (scaled)."""
        if self.k == 0:
            return np.zeros(0), np.zeros(0)
        ym = y if self.mask is None else np.where(self.mask, y, 0.0)
        xty = np.concatenate([b.X.T @ ym for b in self.blocks]) / self.scale
        return (self.inv @ xty) / self.scale, xty

    def fit(self, y: np.ndarray, hac: bool = True, robust_first: int = 0) -> LinearFit:
        """Least squares of ``y`` (all rows; the mask is applied here) on the columns; the
        robust covariance (of the coefficients from ``robust_first`` on) when ``hac``."""
        ym = y if self.mask is None else y[self.mask]
        yy = float(ym @ ym)
        if self.k == 0:
            return LinearFit(np.zeros(0), yy, np.zeros((0, 0)))
        beta, xty = self._solved(y)
        # The residual's sum of squares from the normal matrix: y'y - 2 b'X'y + b'X'X b,
        # without a pass over the columns. Where its terms are large against the result
        # (nearly collinear columns with large coefficients of opposite sign), their rounding
        # would show in a chi-square: the residual is formed instead.
        b = beta * self.scale
        gram = self.gram / np.outer(self.scale, self.scale)
        quad, cross = float(b @ gram @ b), float(b @ xty)
        rss = yy - 2.0 * cross + quad
        size = (
            yy + 2.0 * float(np.abs(b) @ np.abs(xty)) + float(np.abs(b) @ np.abs(gram) @ np.abs(b))
        )
        if rss <= 0.0 or size * self.k * 1e-16 > 1e-11 * rss:
            resid = ym - (
                self.predict(beta) if self.mask is None else self.predict(beta)[self.mask]
            )
            rss = float(resid @ resid)
        # A column all but zero on these rows and nearly collinear with another (a window the
        # flight barely entered) carries no information: its variance is rightly infinite.
        with np.errstate(over="ignore"):
            cov = self.inv / np.outer(self.scale, self.scale)
        fit = LinearFit(beta, rss, cov)
        if hac:
            fit.defer_robust(functools.partial(self.robust, y, beta, robust_first), robust_first)
        return fit

    def robust(self, y: np.ndarray, beta: np.ndarray, first: int = 0) -> np.ndarray:
        """The Newey-West covariance of the coefficients from ``first`` on, of the fit of
        ``y`` with coefficients ``beta``.

        Only the rows of the inverse normal matrix for those coefficients enter: the
        Bartlett-weighted sum runs over their scores alone, so a candidate's covariance
        beside a hundred accepted nuisance columns costs a pass over those columns, not
        their outer products.
        """
        resid = y - self.predict(beta)
        rows_inv = self.inv[first:] / self.scale[None, :]
        v = self.predict_many(rows_inv.T)
        if self.mask is not None:
            v, resid = v[self.mask], resid[self.mask]
        with np.errstate(over="ignore"):
            return _hac(v * resid[:, None]) / np.outer(self.scale[first:], self.scale[first:])

    def predict_many(self, B: np.ndarray) -> np.ndarray:
        """The columns times each column of ``B`` (``(k, m)``), on all rows."""
        e = self._edges
        out = np.zeros((len(self.blocks[0].X), B.shape[1]))
        for i, b in enumerate(self.blocks):
            out += b.X @ B[e[i] : e[i + 1]]
        return out


def solve(
    y: np.ndarray, X: np.ndarray, mask: np.ndarray | None = None, hac: bool = True
) -> LinearFit:
    """Least squares of ``y`` on the columns of ``X`` (rows in ``mask`` only); the robust
    covariance only when ``hac`` (it costs more than the fit)."""
    return Normal(X, mask).fit(y, hac)


def _hac(v: np.ndarray) -> np.ndarray:
    """The Bartlett-weighted sum of the lagged products of the scores ``v`` (one row per
    sample), symmetrised."""
    # The sum of v[t + l] v[t]' over |l| <= HAC_LAG as one product with v smoothed by the
    # weights (zero beyond the ends): one pass over the columns' outer products instead of
    # one per lag (it matters with many columns).
    lags = np.arange(-HAC_LAG, HAC_LAG + 1)
    weights = 1.0 - np.abs(lags) / (HAC_LAG + 1.0)
    s = convolve1d(v, weights, axis=0, mode="constant").T @ v
    return 0.5 * (s + s.T)


def heldout_predict(
    y: np.ndarray,
    X: np.ndarray | None,
    train: np.ndarray,
    nuisance: np.ndarray | None = None,
    normal: Normal | None = None,
) -> np.ndarray:
    """Residual of ``y`` on the rows outside ``train`` from a fit on ``train``.

    Columns flagged in ``nuisance`` (free per-flight nuisance such as a smooth drift, which
    a block's own data must set) are fitted on the training rows along with the rest but
    not extrapolated: they are refitted on the held-out rows to what the others leave.
    ``normal``: ``Normal(X, train)`` when the caller has it already (``X`` may then be None).
    """
    if normal is None:
        assert X is not None
        normal = Normal(X, train)
    e = extrapolated(y, train, nuisance, normal)
    if nuisance is None or not nuisance.any() or normal.k == 0:
        return e
    return nuisance_refitted(e[:, None], normal.columns_on(nuisance, ~train))[:, 0]


def extrapolated(
    y: np.ndarray, train: np.ndarray, nuisance: np.ndarray | None, normal: Normal
) -> np.ndarray:
    """``y`` on the rows outside ``train`` less what the fit on ``train`` (``normal``'s
    rows) predicts there without its ``nuisance`` columns (:func:`heldout_predict` before
    the nuisance is refitted)."""
    test = ~train
    if normal.k == 0:
        return y[test].copy()
    beta = normal.coefficients(y)
    if nuisance is not None and nuisance.any():
        beta = np.where(nuisance, 0.0, beta)
    on_runs = normal.held_out_prediction(beta)
    if on_runs is None:
        return y[test] - normal.predict(beta)[test]
    assert len(on_runs) == int(test.sum()), "the training rows are not the matrix's"
    return y[test] - on_runs


def nuisance_refitted(E: np.ndarray, N: np.ndarray) -> np.ndarray:
    """Each column of ``E`` less its least-squares fit on the nuisance columns ``N`` (the
    held-out rows'): one decomposition of ``N`` for all of them."""
    return E - N @ np.linalg.lstsq(N, E, rcond=None)[0]


def heldout_rms(
    stack: Stack,
    X: np.ndarray,
    offset: np.ndarray | None = None,
    nuisance: np.ndarray | None = None,
) -> dict[str, float]:
    """RMS held-out residual per channel (each block predicted from a fit on the others,
    nuisance columns refitted on the block: :func:`heldout_predict`), in the channel's own
    units (the whitening undone only in scale)."""
    y = stack.y - (offset if offset is not None else 0.0)
    resid = np.zeros(stack.n)
    for b in range(CV_BLOCKS):
        test = stack.block == b
        resid[test] = heldout_predict(y, X, ~test, nuisance)
    out = {}
    for name in stack.names:
        sl = stack.offsets[name]
        prep = stack.preps[name]
        w = np.median(prep.channel.w)
        out[name] = float(np.sqrt(np.mean(resid[sl] ** 2)) * prep.sigma / w)
    return out
