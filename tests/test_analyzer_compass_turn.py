"""Soft iron against what other errors make of the compass channels."""

from __future__ import annotations

from sim_support import doublet_hover, fly_pilot, fly_standard_flight

from quadgs.analyzer.fit import Stack
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import library
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate


def _soft_iron_beside_the_dip(path):
    """Soft iron's fit on the flight at ``path`` with the dip accepted before it."""
    from quadgs.analyzer.select import fit_candidate

    basis = Basis(load_flight(path))
    stack = Stack(basis.channels)
    by_label = {c.label: c for c in library()}
    dip = fit_candidate(stack, basis, by_label["mag_inclination"], [])
    return fit_candidate(stack, basis, by_label["compass_soft_iron"], [dip.term])


def test_soft_iron_in_flight_is_read_at_the_gyros_yaw_not_the_compass_fused_heading(tmp_path):
    # In flight the v2 LQR holds north and the harmonics are an offset and a line in the few
    # degrees the heading wobbles by. Read at the EKF's prior heading, which has fused every
    # earlier compass reading, the compass's own error read itself: beside a 45 deg dip on a
    # north start (no turn, nothing else) they gained a chi-square of 98 at a = -42 deg
    # (refused only because the heading spans 10 deg; on standard-set flight 1, beside a
    # start at 114 deg, 188 at a = -28 deg). Read at the gyro's yaw they gain 12.
    from quadgs.analyzer.select import IC_MIN

    path = tmp_path / "flight.csv"
    fly_pilot(path, doublet_hover, 60.0, seed=3, effects=["mag_inclination:deg=45"])
    scored = _soft_iron_beside_the_dip(path)
    assert scored.ic_gain < IC_MIN, (scored.chi2_gain, scored.beta)


def test_a_drifting_roll_gyro_under_blade_flapping_is_not_read_as_a_dipping_field(tmp_path):
    # Standard-set flight 7's script and start (72 deg), its roll, pitch and yaw gyro ramps
    # and its blade flapping, no dip. The firmware's tilt lags a drifting roll or pitch gyro;
    # turned into the yaw's Euler rate with that tilt, the pitch gyro put the manoeuvres into
    # the gyro's yaw, and the compass against it read a field dipping by 9.0 deg (chi-square
    # 257 beside the drift; 10.8 deg on the flight itself). With the smoothed tilt: 8.
    import numpy as np

    from quadgs.analyzer.select import IC_MIN, fit_candidate

    effects = ["gyro_bias_drift:x=-0.3463,y=0.2607,z=-0.5027", "blade_flapping:k_f=1.523e-05"]
    path = fly_standard_flight(tmp_path / "flight.csv", 7, effects, 72.0)
    basis = Basis(load_flight(path))
    stack = Stack(basis.channels)
    by_label = {c.label: c for c in library()}
    drift = fit_candidate(stack, basis, by_label["gyro_bias_drift"], [])
    dip = fit_candidate(stack, basis, by_label["mag_inclination"], [drift.term])
    assert dip.ic_gain < IC_MIN, (dip.chi2_gain, np.degrees(np.arctan(dip.beta[0])))


def test_a_steep_dip_in_the_take_off_turn_is_the_dips_not_soft_iron(tmp_path):
    # Standard-set flight 35: a field dipping by 64 deg, set down facing -172 deg, no soft
    # iron. The lift-off tilts the vehicle by a few degrees while the take-off turn sweeps
    # the heading through 172 deg, and a steep field turns that tilt into a heading error
    # that changes with the heading. Without the dip's column over the take-off window, read
    # at the turn's heading and the gyros' tilt from the rest, soft iron took it (chi-square
    # gain 47 here beside the dip, a = -1.5 deg, b = -1.4 deg; 226 on the flight). With it:
    # 3, and the dip reads 63.6 deg.
    from sim_support import HOVER_DOUBLETS

    from quadgs.analyzer.select import IC_MIN

    path = tmp_path / "flight.csv"
    simulate(
        HOVER_DOUBLETS.commands(),
        HOVER_DOUBLETS.duration_s,
        seed=335,
        effects=parse_effects(["mag_inclination:deg=64"]),
        heading_deg=-172.0,
    ).write_recording(path)
    scored = _soft_iron_beside_the_dip(path)
    assert scored.ic_gain < IC_MIN, (scored.chi2_gain, scored.beta)


def test_a_lift_off_that_tips_the_vehicle_keeps_the_dip_off_the_turn(tmp_path):
    # Standard-set flight 16: a centre-of-mass offset tips the lift-off by some 30 deg, where
    # the firmware's tilt is 17 deg rms off the gyros' (1.8-5.4 on the set's other turns) and
    # the turn's heading, integrated with it, 5-10 deg off. Read there, the dip's column left
    # the compass a yaw drift the flight does not carry (chi-square gain 135, z = -0.63 deg/s
    # per s, named); kept to the flight's heading, 22.

    from quadgs.analyzer.select import IC_MIN, fit_candidate

    effects = [
        "latency:s=0.01049",
        "compass_bias:deg=6.551",
        "drag:c=0.2136,specific_force=1",
        "blade_flapping:k_f=1.811e-05",
        "ground_effect:k=1.255",
        "com_offset:x=0.0141,y=0.0183",
        "mag_inclination:deg=42.05",
    ]
    path = fly_standard_flight(tmp_path / "flight.csv", 16, effects, -37.0)
    basis = Basis(load_flight(path))
    stack = Stack(basis.channels)
    by_label = {c.label: c for c in library()}
    accepted = []
    for label in ("blade_flapping", "mag_inclination", "drag", "latency"):
        accepted.append(fit_candidate(stack, basis, by_label[label], accepted).term)
    drift = fit_candidate(stack, basis, by_label["gyro_bias_drift"], accepted)
    assert drift.ic_gain < IC_MIN, (drift.chi2_gain, drift.beta)
