"""The ground_effect effect: thrust gain near the floor.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import THRUST_HINT, EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Columns, Design, thrust_columns
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_GROUND_K] = e["k"]


DEFINITION = EffectDef(
    "ground_effect",
    "thrust gain near the floor",
    "Each rotor's thrust is multiplied by 1 / (1 - k (R / 4 z_r)^2) (Cheeseman-Bennett), "
    "z_r that rotor's height above the floor and R the rotor radius; the ratio is capped "
    "at 3. It matters below about two rotor diameters.",
    {"k": param(1.0, "", 0.0, 6.0, (0.5, 2.0), "strength (1: Cheeseman-Bennett)")},
    _apply,
)


# ----------------------------------------------------------------- the analyzer's half
def _rotor_layout(basis: Basis) -> np.ndarray:
    d = basis.params.body.arm_m
    return np.array([[d, 0.0], [0.0, -d], [-d, 0.0], [0.0, d]])


#: The range [ratio] the moments' coefficient may take against the height's strength k. Both
#: are k in the model; the moments' is pulled by the tilt estimate's error at the rotors'
#: arm (k = 2 read as 1.56 from the gyros) and by blade flapping's smooth moments beside it
#: (0.22 against k = 0.92 on dev-set flight 507, true k = 0.87), and a fit of the moments
#: column negative or far above k is some other moment near the floor (a weak motor's, a
#: drift's tilt) that the column stood in for: -5.4 against k = 0.37 on multi-set flight 18.
MOMENT_RATIO = (0.0, 3.0)
#: Standard errors of the moments' coefficient by which it must miss :data:`MOMENT_RATIO`
#: to refuse the fit: a moments column that reads nothing beside blade flapping's free
#: nuisance (-0.00 against k = 1.78 in the joint refit of standard-set flight 15, true
#: k = 1.80) measures no other moment, only none.
MOMENT_SE = 3.0


def _range_offset_m(basis: Basis) -> float:
    """What the range finder reads above the clipped floor reading at rest [m] (0 if none).

    The gain grows as 1 / z^2, and a reading 13 mm high at a 0.15 m landing makes the gain
    there 20 % too small, which the strength then makes up (k = 1.2 for 1.03).
    """
    ch = basis.channels.get("rest_z")
    return max(0.0, float(np.median(ch.y))) if ch is not None and ch.n else 0.0


#: Span [s] over which a thrust error is taken as constant (the height column's share it
#: explains is left to the untested nuisance).
SHARE_WINDOW_S = 6.0


def _window_thrust_share(basis: Basis, height_col: np.ndarray) -> np.ndarray:
    """The part of the height column that a thrust error constant over each window explains.

    Per window, the column's weighted projection (after each segment's free start value and
    rate) on the thrust's own height column, T cos / m: what a payload, a sagging pack or a
    tilt error of that window would give as well.
    """
    ch = basis.channels["z"]
    thrust = basis.nominal.thrust_N.sum(axis=1) * basis.cos_tilt_grid / basis.params.body.mass_kg
    tm = basis.dynamic_columns({"z": thrust})["z"]

    def detrended(v: np.ndarray) -> np.ndarray:
        out = np.zeros(ch.n)
        for s in np.unique(ch.seg):
            idx = np.flatnonzero(ch.seg == s)
            t = ch.t_s[idx]
            A = np.vander(t - t.mean(), 2) * ch.w[idx, None]
            b = v[idx] * ch.w[idx]
            out[idx] = b - A @ np.linalg.lstsq(A, b, rcond=None)[0]
        return out

    g, u = detrended(height_col), detrended(tm)
    # Whole segments per window (by their middle), so that no segment's free start height and
    # rate meet two coefficients.
    nseg = int(ch.seg.max()) + 1
    mid = np.bincount(ch.seg, ch.t_s, nseg) / np.maximum(np.bincount(ch.seg, None, nseg), 1)
    win = np.floor(mid[ch.seg] / SHARE_WINDOW_S).astype(np.int64)
    out = np.zeros(ch.n)
    for w in np.unique(win):
        idx = np.flatnonzero(win == w)
        uu = float(u[idx] @ u[idx])
        if uu > 0:
            out[idx] = tm[idx] * float(g[idx] @ u[idx]) / uu
    return out


@dataclass
class GroundEffect(Candidate):
    """Thrust x 1 / (1 - k (R / 4 z_r)^2), z_r each rotor's height (Cheeseman-Bennett).

    With ``hover_free`` the height column's share that a thrust error constant over each
    :data:`SHARE_WINDOW_S` window explains (:func:`_window_thrust_share`) is an untested
    nuisance with a coefficient of its own: k is then read from how the gain changes with
    the height within a window (take-offs, landings, height steps), not from its level.
    """

    hover_free: bool = False

    def _gain_columns(self, basis: Basis, k0: float) -> list[Columns]:
        key = ("ground", round(k0, 3))
        if key not in basis.cache:
            f = basis.flight
            col = f.col
            h_row = col["z"] * np.cos(col["phi"]) * np.cos(col["theta"])
            rog = basis.row_of_grid
            # Height between range reads by interpolation: in a fast take-off the held
            # reading lags by up to 40 ms, centimetres where the gain changes fastest. Only
            # the last 40 ms before a sample see that sample's reading, a negligible weight
            # in the double integral the column enters.
            upd = np.flatnonzero(f.range_update)
            h = np.interp(basis.grid_t_s, f.t_s[upd], h_row[upd] - _range_offset_m(basis))
            phi_s, theta_s = basis.smoothed_attitude()
            phi, theta = phi_s[rog], theta_s[rog]
            radius = basis.params.rotor.radius_m
            layout = _rotor_layout(basis)

            def gain(h_m: np.ndarray) -> np.ndarray:
                c = (radius / (4.0 * np.maximum(h_m, 0.03))) ** 2
                c = np.where(h > 0.7, 0.0, c)
                return c / np.maximum(1.0 - k0 * c, 0.2)

            thrust = basis.nominal.thrust_N
            d_rotor = np.zeros_like(thrust)
            for i, (x, y) in enumerate(layout):
                d_rotor[:, i] = thrust[:, i] * gain(
                    h + np.sin(theta) * x - np.cos(theta) * np.sin(phi) * y
                )
            # The gain's roll and pitch moments are one column with its own coefficient
            # beside the height column: near the floor every motor's share of the control
            # moment grows with the gain, and the lower rotor lifts more. Left out, they were
            # taken by an inertia 50-98 % low or a centre-of-mass offset. Their size hangs on
            # the tilt estimate's error at the rotors' 0.29 m arm (fitted with the strength,
            # the gyro channels pulled k = 2 to 1.56), so k is read from the height alone. The
            # common gain and the tilt's differential are not split: the controller's
            # differential thrust answers the tilt, and the two columns' coefficients ran
            # to -18 and 0.7 on a k = 2 flight.
            full = thrust_columns(basis, d_rotor)
            basis.cache[key] = [
                {"z": full["z"]},
                {a: full[a] for a in ("p", "q") if a in full},
            ]
        return basis.cache[key]  # type: ignore[return-value]

    def _share_column(self, basis: Basis, k0: float, height: Columns) -> Columns:
        key = ("ground_share", round(k0, 3))
        if key not in basis.cache:
            basis.cache[key] = {"z": _window_thrust_share(basis, height["z"])}
        return basis.cache[key]  # type: ignore[return-value]

    def design(self, basis: Basis, theta: object) -> Design:
        k0 = 1.0 if theta is None else float(theta)  # type: ignore[arg-type]
        height, moments = self._gain_columns(basis, k0)
        columns = [c for c in (height, moments) if c]
        # Both columns are tested: at the 0.3-0.5 m where a flight mostly hovers the height
        # gain is under 1 % (a few grams of payload), and the moments are most of the
        # evidence (multi-set flight 3: chi-square 10 in the height, 558 in the moments).
        if not self.hover_free or not height:
            return Design(columns)
        return Design([*columns, self._share_column(basis, k0, height)], tested=len(columns))

    def refine(self, theta, beta):
        return float(np.clip(beta[0], 0.0, 6.0))

    def parameters(self, basis, theta, beta, se, theta_se):
        return {"k": float(beta[0])}, {"k": float(se[0])}

    def implausible(self, basis, theta, beta, se):
        if beta[0] <= 0:
            return "less thrust near the floor, not more"
        if beta[0] < 0.25:
            return "k under 0.25"
        moments = len(self._gain_columns(basis, float(theta or 1.0))[1]) > 0  # type: ignore[arg-type]
        low, high = (r * beta[0] for r in MOMENT_RATIO)
        tol = MOMENT_SE * float(se[1]) if moments and len(se) > 1 and np.isfinite(se[1]) else 0.0
        if moments and not low - tol <= beta[1] <= high + tol:
            return (
                f"its roll and pitch moments read a strength of {beta[1]:.2f} against "
                f"k = {beta[0]:.2f} in the height: another moment, not the floor's"
            )
        return ""


def _candidates() -> list[Candidate]:
    return [
        GroundEffect("ground_effect", "", ("k",), "z", "height", THRUST_HINT, "thrust"),
        GroundEffect(
            "ground_effect",
            "height changes",
            ("k",),
            "z",
            "height",
            THRUST_HINT,
            "thrust",
            hover_free=True,
        ),
    ]


ANALYSIS = EffectAnalysis(
    "ground_effect",
    _candidates,
    ("z", "p", "q"),
    "extra thrust below about 0.7 m in the height channel: needs time near the floor "
    "(take-off, landing, a low hover)",
    # The strength is read from the height, and its gain there is the floor of later height
    # effects; the moments' coefficient is tested with it but only checked against k.
    minor_channels=("p", "q"),
    # One strength per flight: the two variants read the same gain.
    variants_exclusive=True,
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
