"""The mass effect: mass differs (a payload).

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import THRUST_HINT, EffectAnalysis, Entry
from quadgs.analyzer.effects import Candidate, Design, specific_force_thrust_column
from quadgs.analyzer.flight import runs
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, EffectError, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_MASS] = e["kg"] if e["kg"] > 0 else m[plant.M_MASS] + e["delta_kg"]
    if m[plant.M_MASS] <= 0:
        raise EffectError(f"effect 'mass': the mass would be {m[plant.M_MASS]} kg")


DEFINITION = EffectDef(
    "mass",
    "mass differs (a payload)",
    "The vehicle's mass is the nominal 0.976 kg plus delta_kg, or kg when given.",
    {
        "delta_kg": param(0.05, "kg", -0.5, 1.0, (-0.1, 0.2), "change from the nominal"),
        "kg": param(0.0, "kg", 0.0, 3.0, None, "the mass itself (0: use delta_kg)"),
    },
    _apply,
    neutral={"delta_kg": 0.0},
)


# ----------------------------------------------------------------- the analyzer's half
#: Largest mass change [fraction of the nominal mass] read as a payload (see SAG_MAX_LOSS).
MASS_MAX_FRACTION = 0.25


def delta_kg(coefficient_kg: float, mass_kg: float) -> float:
    """The mass change [kg] that the mass column's coefficient [kg] stands for.

    The column is the nominal vertical acceleration's derivative at the nominal mass,
    ``-a / m`` per kg, while a vehicle of mass ``m + dm`` accelerates by
    ``a m / (m + dm)``: its change ``-a dm / (m + dm)`` is exactly the column times
    ``b = m dm / (m + dm)``, so ``dm = b m / (m - b)``. Read as ``dm`` itself, ``b``
    came out 6 % short of a 76 g lighter vehicle and 9 % short of a 100 g payload.
    """
    return coefficient_kg * mass_kg / (mass_kg - coefficient_kg)


@dataclass
class Mass(Candidate):
    """The mass differs by delta_kg, from the start or from a take-off after a landing.

    With ``accelerometer`` it is read from the z accelerometer alone, and only where that
    reads specific force (:func:`~quadgs.analyzer.effects.gravity_reference` false; no
    columns elsewhere): thrust over the true mass at any tilt, ``-(T / m) / m`` per kg of
    coefficient as in the height. Without drag such an accelerometer reads no tilt on x and
    y, so the firmware's tilt and the thrust's vertical part in the height are off by
    1-4 % (9-16 deg rms), and that error, not the payload, fills the height's thrust level:
    standard-set flight 33's 53 g lighter vehicle read a robust Wald statistic of 8 in the
    height and 55 in the z accelerometer.
    """

    accelerometer: bool = False

    def grid(self, basis: Basis) -> Sequence[object]:
        # A payload is put on or taken off while the vehicle sits on the floor (it has no
        # release to drop one in flight): the change times are the take-offs after a
        # landing. A step free to fall anywhere in flight was the stand-in of a weak
        # motor's, a ground effect's or a gyro error's thrust deficit over part of a flight.
        f = basis.flight
        take_offs = [float(f.t_s[start]) for start, _ in runs(f.airborne)[1:]]
        return [None, *take_offs]

    def design(self, basis: Basis, theta: object) -> Design:
        key = ("mass", self.accelerometer, theta)
        if key not in basis.cache:
            m = basis.params.body.mass_kg
            if self.accelerometer:
                f = -basis.nominal.thrust_N.sum(axis=1) / m**2
            else:
                f = -basis.accelerations(basis.nominal.thrust_N)["z"] / m
            if theta is not None:
                f = np.where(basis.grid_t_s >= float(theta), f, 0.0)  # type: ignore[arg-type]
            if self.accelerometer:
                basis.cache[key] = specific_force_thrust_column(basis, f)
            else:
                basis.cache[key] = basis.dynamic_columns({"z": f})
        columns = basis.cache[key]
        return Design([columns] if columns else [])

    def extra_dof(self, theta: object) -> int:
        # A free change time is a parameter too (pitfall: steps overfit drifts).
        return 0 if theta is None else 1

    def parameters(self, basis, theta, beta, se, theta_se):
        m = basis.params.body.mass_kg
        b = float(beta[0])
        out = {"delta_kg": delta_kg(b, m)}
        unc = {"delta_kg": float(se[0]) * m**2 / (m - b) ** 2}
        if theta is not None:
            out["_change_time_s"] = float(theta)  # type: ignore[arg-type]
            unc["_change_time_s"] = float(theta_se)
        return out, unc

    def implausible(self, basis, theta, beta, se):
        m = basis.params.body.mass_kg
        limit_kg = MASS_MAX_FRACTION * m
        # A coefficient of m or more is no finite mass (its change would be unbounded).
        dm = delta_kg(float(beta[0]), m) if beta[0] < m else np.inf
        if abs(dm) > limit_kg:
            return (
                f"{1000 * dm:+.0f} g is more than {100 * MASS_MAX_FRACTION:.0f} % of the "
                "vehicle: not a payload it carries or drops"
            )
        return "under 10 g" if abs(dm) < 0.010 else ""

    def sim_spec(self, params):
        return [f"mass:delta_kg={params['delta_kg']:.6g}"]


def _candidates() -> list[Candidate]:
    return [
        Mass("mass", "", ("delta_kg",), "z", "time", THRUST_HINT, "thrust"),
        Mass(
            "mass",
            "z accelerometer",
            ("delta_kg",),
            "az",
            "time",
            THRUST_HINT,
            "thrust",
            accelerometer=True,
        ),
    ]


ANALYSIS = EffectAnalysis(
    "mass",
    _candidates,
    ("z", "az"),
    "a constant (or from one moment on) thrust deficit in the height channel (or the z "
    "accelerometer, when it reads specific force)",
    # One mass per flight: the two variants read the same payload.
    variants_exclusive=True,
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
