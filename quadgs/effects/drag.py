"""The drag effect: aerodynamic drag on translation.

Both halves of its registry entry: the simulator's definition (parameters, documentation
and how it changes the model vector) and the analyzer's candidates and analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.effect_analysis import EffectAnalysis, Entry
from quadgs.analyzer.effects import DRAG_TAU_GRID_S, Candidate, Design, specific_force_offset
from quadgs.analyzer.model import Basis
from quadgs.simulator import plant
from quadgs.simulator.effect_defs import EffectDef, ParamSpec, param
from quadgs.simulator.params import VehicleParams


# ---------------------------------------------------------------- the simulator's half
def _apply(m: np.ndarray, e: dict[str, float], params: VehicleParams) -> None:
    m[plant.M_DRAG] = e["c"]
    if e["specific_force"]:
        m[plant.M_SPECIFIC_FORCE] = 1.0


DEFINITION = EffectDef(
    "drag",
    "aerodynamic drag on translation",
    "A force -c (u, v) on the body x and y axes; the accelerometer then reads specific "
    "force (specific_force = 1), as a real one does, so x and y read the tilt low-passed "
    "with the time constant m / c.",
    {
        "c": param(0.2, "N s/m", 0.0, 5.0, (0.05, 0.5), "drag coefficient"),
        "specific_force": ParamSpec(1, "0/1", True, 0, 1, None, "accelerometer reads it"),
    },
    _apply,
)


# ----------------------------------------------------------------- the analyzer's half
@dataclass
class Drag(Candidate):
    """Translational drag ``F = -c (u, v)`` [N s/m], seen by the specific-force accelerometer
    it comes with (MODEL.md): x and y read the tilt low-passed with tau = m / c, profiled.

    Like ``accel_specific_force`` (its limit), each of x and y and z must show the reading:
    refused there on z, blade flapping's and a drifting gyro's x and y residual was named a
    drag instead (standard-set flight 7).

    The tilt low-passed is the one flown (:meth:`Basis.tilt_detrended`), not the tilt
    reference a drifting gyro carries off: beside a drift the reference's error ran the
    profile to the grid's end and ``accel_specific_force``, whose zero reading takes that
    error whole, was named in the drag's place (standard-set flight 24)."""

    def design(self, basis: Basis, theta: object) -> Design:
        return Design([], specific_force_offset(basis, float(theta)))  # type: ignore[arg-type]

    def extra_dof(self, theta: object) -> int:
        # The lag is a parameter the fit chose: at tau = inf the candidate is
        # accel_specific_force's, which gained 6-12 less than a drag at tau = 13-16 s on
        # specific-force flights with other effects (the profile still falling at its end),
        # enough for drag to be named in its place.
        return 1

    def parameters(self, basis, theta, beta, se, theta_se):
        m = basis.params.body.mass_kg
        tau = float(theta)  # type: ignore[arg-type]
        unc = m * theta_se / tau**2 if np.isfinite(theta_se) else float("nan")
        return {"c": m / tau, "_tau_s": tau}, {"c": float(unc), "_tau_s": float(theta_se)}

    def implausible(self, basis, theta, beta, se):
        c = basis.params.body.mass_kg / float(theta)  # type: ignore[arg-type]
        return "c under 0.05 N s/m reads like no drag" if c < 0.05 else ""

    def sim_spec(self, params):
        return [f"drag:c={params['c']:.6g}"]


def _candidates() -> list[Candidate]:
    return [
        Drag(
            "drag",
            "",
            (),
            "ax",
            "tilt",
            "roll and pitch doublets of a few seconds show how fast the accelerometer's tilt "
            "reading follows the gyros' (m / c); hovers cannot tell drag from none",
            "accel",
            grid_values=list(DRAG_TAU_GRID_S),
            offset_parts=(("ax", "ay"), ("az",)),
        )
    ]


ANALYSIS = EffectAnalysis(
    "drag",
    _candidates,
    ("ax", "ay", "az"),
    "the accelerometers' tilt reading lagging the gyros' by m / c: needs roll or pitch doublets",
    excludes=("accel_specific_force",),
)

#: The registry's entry: both halves under one id.
ENTRY = Entry(DEFINITION, ANALYSIS)
