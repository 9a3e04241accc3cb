"""The candidates a vehicle identified from its log supports, as the selection reads them.

Each is a :class:`~quadgs.analyzer.effects.Candidate` over the channels of
:class:`~quadgs.analyzer.identified_basis.IdentifiedBasis`, judged by the same stepwise
selection and four-test acceptance as the thesis twin's (:mod:`quadgs.analyzer.select`);
each adds a plain-words account a pilot understands (:meth:`Candidate.remarks`).

- weak motor, one candidate per motor in the log's numbering: the mean moment it leaves
  along its own arm *and* of its own yaw sign (a centre-of-mass offset leaves one without
  yaw, a yaw trim one without roll and pitch), from the start or from a moment on (a motor
  that failed in flight). Flown hard or gently the balance holds, so an aggressive healthy
  flight is not a motor fault.
- battery sag: thrust per command falls with ``(V / V_0)^2`` when the log has the voltage,
  else with the energy drawn so far.
- ground effect: thrust per command rises as ``1 / (1 - a / h^2)`` near the floor.
- mass change: thrust per command against the reference flight's (``--reference``).
- drag: the body-horizontal specific force goes with ``-d v`` (rotor drag).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import constants

from quadgs.analyzer.effects import Candidate, Design

#: Mean airborne tilt [deg] past which a flight counts as mostly forward flight.
FORWARD_TILT_DEG = 10.0
#: The moment-balance channels of :class:`~quadgs.analyzer.identified_basis.IdentifiedBasis`.
MOMENT_AXES = ("moment_roll", "moment_pitch", "moment_yaw")
#: What the candidates read of the flight: an
#: :class:`~quadgs.analyzer.identified_basis.IdentifiedBasis` (which imports this module for
#: its channel names; named here without importing it back).
IdentifiedBasis = Any

#: Smallest material size of each candidate's parameter: a weak motor's thrust loss, the
#: battery's loss over the flight [fractions], the thrust gain at the lowest height, a mass
#: change [fractions] and drag [m/s^2 per m/s].
MATERIAL_WEAK_MOTOR = 0.08
MATERIAL_SAG = 0.02
#: A fitted battery sag must agree with the log's own change of thrust per command over the
#: same time to within this [-] (10 points), or this share of the measured change.
SAG_AGREE = 0.10
SAG_AGREE_SHARE = 0.3
#: A fitted sag more than this many times what (V/V0)^2 gives for the voltage's fall, plus
#: this slack [-] (the law's change is small on a short flight), is refused: at a fixed duty
#: a motor's speed goes with the voltage and its thrust with the speed squared, so the
#: voltage alone explains (V/V0)^2; robert_lefebvre_octo_PM.log's fit said 3.4 times that
#: where the log itself measured 1.2 times.
SAG_PAST_LAW = 2.0
SAG_SLACK = 0.03
#: The flight's last voltage [V] this far under the last fifth's mean is said to be outside
#: the range the log measures the thrust per command over.
END_DIP_V = 0.05
MATERIAL_GROUND_EFFECT = 0.015
MATERIAL_MASS_CHANGE = 0.03
MATERIAL_DRAG = 0.05
#: A weak motor explains at least this share of the mean moment imbalance ...
WEAK_EXPLAINS = 0.6
#: ... and at least this share of the yaw imbalance its loss predicts (a centre-of-mass
#: offset has none).
WEAK_YAW_SHARE = 0.4
#: Largest ground-effect strength searched [m^2] (a / h^2 is clipped at :data:`GE_CLIP`).
GE_MAX_M2 = 0.05
GE_CLIP = 0.5


@dataclass
class IdentifiedCandidate(Candidate):
    """A candidate of the identified vehicle: no thesis-simulator spec to replay it with."""

    def sim_spec(self, params: dict[str, float]) -> list[str]:
        """None: the thesis simulator does not fly this vehicle."""
        return []


@dataclass
class WeakMotor(IdentifiedCandidate):
    """One motor makes less thrust than its command asks for, so the controller keeps it
    working harder than its share to hold the vehicle level."""

    motor: int = 1

    def grid(self, basis: IdentifiedBasis) -> Sequence[object]:  # type: ignore[override]
        """The block the weakness starts in: 0 (the whole flight) or a later one."""
        n = len(basis.block_rows)
        return [0, *range(3, n - 2)]

    def _column(self, basis: IdentifiedBasis, start: int) -> np.ndarray:
        share = basis.block_share[:, self.motor - 1]
        return np.where(np.arange(len(share)) >= start, share, 0.0)

    def design(self, basis: IdentifiedBasis, theta: object) -> Design:  # type: ignore[override]
        g = basis.vehicle.geometry.moment_rows[:, self.motor - 1]  # type: ignore[union-attr]
        start = int(theta)  # type: ignore[call-overload]
        moments = {name: g[k] * self._column(basis, start) for k, name in enumerate(MOMENT_AXES)}
        # The thrust the motor does not make (k u_lag^2 of it from the onset on) is a fixed
        # part at the loss the moments alone give: they say which motor and how weak, and a
        # thrust deficit (a heavier vehicle) must not make a motor look weak.
        num = sum(float(basis.channels[n].y @ c) for n, c in moments.items())
        den = sum(float(c @ c) for c in moments.values())
        loss = max(num / den, 0.0) if den > 0 else 0.0
        t = basis.samples.t_s[basis.air_rows]
        on = t >= (basis.block_t_s[start] if start else -np.inf)
        lost = basis.thrust_gain_mps2 * basis.lagged[basis.air_rows, self.motor - 1] * on
        return Design([moments], offset={"thrust": basis.pool("thrust", -loss * lost)})

    def consistency(
        self, basis: IdentifiedBasis, theta: object, loss: float
    ) -> tuple[float, float]:
        """Share of the mean imbalance (from the onset on) the loss explains, and the share
        of the yaw imbalance it predicts that the log shows."""
        start = int(theta)  # type: ignore[call-overload]
        v = np.array([basis.channels[n].y[start:].mean() for n in MOMENT_AXES])
        g = basis.vehicle.geometry.moment_rows[:, self.motor - 1]  # type: ignore[union-attr]
        d = loss * float(basis.block_share[start:, self.motor - 1].mean())
        r = v - d * g
        explained = 1.0 - float(r @ r) / max(float(v @ v), 1e-30)
        yaw_share = float(v[2] / (d * g[2])) if d > 0 else 0.0
        return explained, yaw_share

    def parameters(self, basis, theta, beta, se, theta_se):  # type: ignore[override]
        loss = float(beta[0])
        params = {"motor": float(self.motor), "loss": loss}
        start = int(theta)
        onset = float(basis.block_t_s[start]) if start else float("-inf")
        if start:
            params["_onset_s"] = onset
        saturated, lost = basis.saturation(self.motor, onset)
        if saturated > 0:
            params["_saturated_s"] = saturated
        if lost is not None:
            params["_lost_control_s"] = lost
        return params, {"loss": float(se[0])}

    def implausible(self, basis, theta, beta, se):  # type: ignore[override]
        loss = float(beta[0])
        if loss <= 0:
            return "the motor would make more thrust than its command, not less"
        if loss < MATERIAL_WEAK_MOTOR:
            return f"a loss of {100 * loss:.0f} % is under {100 * MATERIAL_WEAK_MOTOR:.0f} %"
        explained, yaw_share = self.consistency(basis, theta, loss)
        if explained < WEAK_EXPLAINS or yaw_share < WEAK_YAW_SHARE:
            return (
                f"the imbalance is not this motor's: it explains {100 * explained:.0f} % of it "
                f"and {100 * yaw_share:.0f} % of the yaw it predicts shows (a misplaced centre "
                "of mass or a yaw trim)"
            )
        return ""

    def remarks(self, basis: IdentifiedBasis, params: dict[str, float]) -> str:
        """What the motor did, in the log's numbering."""
        text = (
            f" Motor {self.motor} (the log's numbering) makes about "
            f"{100 * params['loss']:.0f} % less thrust than its command asks for; the "
            "imbalance is along that motor's arm and of its spin direction, which a misplaced "
            "centre of mass or a yaw trim would not give."
        )
        s = basis.samples
        tilt = float(np.mean(s.tilt_deg[s.airborne])) if s.airborne.any() else 0.0
        if tilt > FORWARD_TILT_DEG:
            # A rotor in fast forward flight is loaded by its own aerodynamics too (the
            # front and rear rotors see different inflow): that imbalance is no motor's.
            text += (
                f" The flight was mostly forward flight (mean tilt {tilt:.0f} deg), where the "
                "rotors' aerodynamics load the motors unequally too: confirm it in a hover."
            )
        if "_onset_s" in params:
            text += f" It became weak at about {params['_onset_s']:.0f} s."
        if "_saturated_s" in params:
            text += f" It ran at full command for {params['_saturated_s']:.1f} s."
        if "_lost_control_s" in params:
            text += (
                f" At {params['_lost_control_s']:.1f} s it was saturated and the attitude ran "
                "away from its setpoint: control was lost there."
            )
        return text


@dataclass
class BatterySag(IdentifiedCandidate):
    """Battery sag: the same motor command makes less and less thrust as the battery
    empties, so the motors need more command for the same lift."""

    def design(self, basis: IdentifiedBasis, theta: object) -> Design:  # type: ignore[override]
        x = basis.sag_variable
        scale = 1.0 if self.variant == "voltage" else -2.0
        return Design([{"thrust": basis.pool("thrust", scale * x * basis.nominal_thrust())}])

    @staticmethod
    def _end_state(basis: IdentifiedBasis) -> float:
        """The battery's state at the end of the flight: its last 2 % of samples."""
        x = basis.sag_variable
        return float(np.median(x[-max(10, len(x) // 50) :]))

    def _loss_at_end(self, basis: IdentifiedBasis, b: float) -> float:
        end = self._end_state(basis)
        if self.variant == "voltage":
            return -b * end
        return 1.0 - (1.0 - b * end) ** 2

    def _fifths_change(self, basis: IdentifiedBasis, b: float) -> float | None:
        """The fitted model's change [-] of the thrust per command between the spans of the
        measured first and last fifth (:class:`BatteryEvidence`), so the two numbers say
        the same thing; None where the log has too few bins to measure it."""
        ev = basis.battery
        if ev.gain_change is None:
            return None
        x = basis.sag_variable
        if self.variant != "voltage":
            x = -2.0 * x
        t = basis.samples.t_s[basis.air_rows]
        S = basis.lagged.sum(axis=1)[basis.air_rows]
        gains = []
        for lo, hi in ev.fifth_spans_s():
            sel = (t >= lo) & (t <= hi)
            if not sel.any():
                return None
            gains.append(float(np.sum(S[sel] * (1.0 + b * x[sel])) / np.sum(S[sel])))
        return gains[1] / gains[0] - 1.0

    def parameters(self, basis, theta, beta, se, theta_se):  # type: ignore[override]
        b = float(beta[0])
        loss = self._loss_at_end(basis, b)
        # The law at the flight's last voltage is kept for comparisons (the evaluation's truth
        # is there) but not stated: that voltage often dips under a full load where the log
        # no longer measures the thrust per command (underpowered.log ran flat out).
        values = {"_loss_at_last_voltage": loss, "_per_state": b}
        errors = {"_loss_at_last_voltage": abs(loss) * float(se[0]) / max(abs(b), 1e-12)}
        fifths = self._fifths_change(basis, b)
        if fifths is not None:
            values["change_first_to_last_fifth"] = fifths
            values["measured_change_first_to_last_fifth"] = basis.battery.gain_change
        return values, errors

    def implausible(self, basis, theta, beta, se):  # type: ignore[override]
        loss = self._loss_at_end(basis, float(beta[0]))
        if loss <= 0:
            return "the thrust per command grows, a battery's does not"
        if loss < MATERIAL_SAG:
            return f"{100 * loss:.1f} % thrust lost by the end is under 2 %"
        fitted = self._fifths_change(basis, float(beta[0]))
        measured = basis.battery.gain_change
        if (
            fitted is not None
            and measured is not None
            and abs(fitted - measured) > max(SAG_AGREE, SAG_AGREE_SHARE * abs(measured))
        ):
            return (
                f"the fit changes the thrust per command {100 * fitted:+.1f} % from the "
                f"first to the last fifth of the flight where the log measures "
                f"{100 * measured:+.1f} %: it follows something else in the thrust"
            )
        law = self._voltage_law_change(basis)
        if fitted is not None and law is not None and -fitted > SAG_PAST_LAW * -law + SAG_SLACK:
            return (
                f"the fit changes the thrust per command {100 * fitted:+.1f} % from the first "
                f"to the last fifth of the flight, {fitted / law:.1f} times the "
                f"{100 * law:+.1f} % that (V/V0)^2 gives for the voltage's fall: more than a "
                "battery's sag, so something else drains the thrust per command"
            )
        return ""

    def _voltage_law_change(self, basis: IdentifiedBasis) -> float | None:
        """What thrust going with ``(V/V0)^2`` changes [-] between the voltages under load
        of the first and last fifth (10 s means), or None without them."""
        ev = basis.battery
        if self.variant != "voltage" or ev.gain_change is None or not np.isfinite(ev.bin_v).all():
            return None
        v0, v1 = float(np.mean(ev.bin_v[ev.first])), float(np.mean(ev.bin_v[ev.last]))
        law = (v1 / v0) ** 2 - 1.0
        return law if law < 0 else None

    def remarks(self, basis: IdentifiedBasis, params: dict[str, float]) -> str:
        """The change over the span the log's own thrust per command measures, and the
        voltages that span covers: the law is not stated beyond them."""
        if "change_first_to_last_fifth" not in params:
            return (
                f" The thrust per command fell {basis.sag_words}: by the fitted law about "
                f"{100 * params['_loss_at_last_voltage']:.1f} % less at the end of the flight "
                "than at its start; the flight is too short for the log's own thrust per "
                "command to be measured over its fifths, so nothing in the log checks that number."
            )
        ev = basis.battery
        (a0, a1), (b0, b1) = ev.fifth_spans_s()
        text = (
            f" The thrust per command fell {basis.sag_words}: from the first ({a0:.0f}-{a1:.0f} s) "
            f"to the last fifth ({b0:.0f}-{b1:.0f} s) of the analysed time "
            f"{100 * params['change_first_to_last_fifth']:+.1f} % by the fit and "
            f"{100 * params['measured_change_first_to_last_fifth']:+.1f} % by the log's own thrust "
            "per command"
        )
        if self.variant != "voltage" or not np.isfinite(ev.bin_v).any():
            return text + " (the law is stated over that span only)."
        v_first = float(np.nanmean(ev.bin_v[ev.first]))
        v_last = float(np.nanmean(ev.bin_v[ev.last]))
        law = self._voltage_law_change(basis)
        text += f", at {v_first:.2f} and {v_last:.2f} V under load (10 s means"
        if law is not None:
            text += f", over which (V/V0)^2 alone gives {100 * law:+.1f} %"
        text += "): the law is stated over that range only"
        s = basis.samples
        rows = basis.air_rows
        v_end = float(np.median(s.voltage_v[rows][-max(10, len(rows) // 50) :]))
        if v_end < v_last - END_DIP_V:
            text += (
                f"; the voltage went on down to {v_end:.2f} V by the end, where the log does not "
                "measure the thrust per command, so the law is not extrapolated there"
            )
        return text + "."


def _floor_check(basis: IdentifiedBasis, a_m2: float) -> str:
    """The fitted ground effect beside the log's own thrust per command in the lowest
    height bin against free air, or why the log cannot show it."""
    ev = basis.floor
    if ev is None:
        return (
            " The log cannot check this sample by sample (its specific thrust is the "
            "height differentiated twice)."
        )
    if not np.isfinite(ev.free_gain):
        return " The log cannot check this: the flight has too little time in free air."
    s = basis.samples
    S = basis.lagged.sum(axis=1)
    for k in np.flatnonzero(np.isfinite(ev.gain)):
        lo, hi = float(ev.edges_m[k]), float(ev.edges_m[k + 1])
        h = np.nan_to_num(s.height_m, nan=-1.0)
        sel = s.airborne & (h >= lo) & (h < hi)
        if not sel.any():
            continue
        # The fit over the same samples the bin measures, weighted as its mean is.
        lift = 1.0 / (1.0 - np.minimum(a_m2 / np.maximum(h[sel], 1e-3) ** 2, 0.9))
        fitted = float(np.sum(S[sel] * lift) / np.sum(S[sel]) - 1.0)
        measured = float(ev.gain[k] / ev.free_gain - 1.0)
        return (
            f" At {lo:g}-{hi:g} m the fit gives {100 * fitted:+.1f} % and the log's own thrust "
            f"per command {100 * measured:+.1f} % against free air."
        )
    return ""


@dataclass
class GroundEffect(IdentifiedCandidate):
    """Ground effect: near the floor the rotors push against their own downwash, so the
    same command lifts more."""

    grid_values: Sequence[object] = (0.0,)

    def _c(self, basis: IdentifiedBasis) -> np.ndarray:
        h = basis.samples.height_m[basis.air_rows]
        return 1.0 / np.maximum(h, 0.05) ** 2

    def design(self, basis: IdentifiedBasis, theta: object) -> Design:  # type: ignore[override]
        # theta: the strength a [1e-3 m^2] the column is linearised at; the coefficient is a
        # [m^2], so the fit's a feeds back as the next theta until they agree.
        c = self._c(basis)
        a0 = 1e-3 * float(theta)  # type: ignore[arg-type]
        x = np.minimum(a0 * c, GE_CLIP)
        col = np.where(a0 * c < GE_CLIP, c, 0.0) / (1.0 - x)
        return Design([{"thrust": basis.pool("thrust", col * basis.nominal_thrust())}])

    def refine(self, theta: object, beta: np.ndarray) -> object | None:
        """The fitted strength as the next linearisation point [1e-3 m^2]."""
        return float(np.clip(1e3 * float(beta[0]), 0.0, 1e3 * GE_MAX_M2))

    def _low_m(self, basis: IdentifiedBasis) -> float:
        # The low end of the airborne heights, not the last centimetres of a landing.
        return float(np.nanpercentile(basis.samples.height_m[basis.air_rows], 5))

    def parameters(self, basis, theta, beta, se, theta_se):  # type: ignore[override]
        a = float(beta[0])
        low = self._low_m(basis)
        gain = 1.0 / (1.0 - min(a / max(low, 0.05) ** 2, GE_CLIP)) - 1.0
        return (
            {"a_m2": a, "_thrust_gain_at_lowest": gain, "_lowest_height_m": low},
            {"a_m2": float(se[0])},
        )

    def implausible(self, basis, theta, beta, se):  # type: ignore[override]
        params, _ = self.parameters(basis, theta, beta, se, 0.0)
        if params["a_m2"] <= 0:
            return "less lift near the floor, not more"
        if params["_thrust_gain_at_lowest"] < MATERIAL_GROUND_EFFECT:
            return (
                f"{100 * params['_thrust_gain_at_lowest']:.1f} % more thrust at the lowest "
                "height is under 1.5 %"
            )
        return ""

    def remarks(self, basis: IdentifiedBasis, params: dict[str, float]) -> str:
        """How much at the lowest height, and down to where."""
        a = params["a_m2"]
        text = (
            f" {100 * params['_thrust_gain_at_lowest']:.1f} % more thrust at "
            f"{params['_lowest_height_m']:.2f} m, fading with the square of the height "
            f"(1 / (1 - a / h^2), a = {a:.3g} m^2): below about {2 * np.sqrt(a / 0.02):.1f} m."
        )
        return text + _floor_check(basis, a)


@dataclass
class MassChange(IdentifiedCandidate):
    """Mass change: the same lift takes a different motor command than on the reference
    flight, so the vehicle is heavier or lighter."""

    def design(self, basis: IdentifiedBasis, theta: object) -> Design:  # type: ignore[override]
        return Design([{"thrust": basis.pool("thrust", -basis.nominal_thrust())}])

    def parameters(self, basis, theta, beta, se, theta_se):  # type: ignore[override]
        # thrust = k_ref (1 - b) S: the reference's command made 1 / (1 - b) times the lift.
        b = float(beta[0])
        change = b / (1.0 - b)
        params = {"mass_change": change}
        mass = basis.table.vehicle.mass_kg
        if mass:
            params["_mass_change_kg"] = change * mass
        return params, {"mass_change": float(se[0]) / (1.0 - b) ** 2}

    def implausible(self, basis, theta, beta, se):  # type: ignore[override]
        change = self.parameters(basis, theta, beta, se, 0.0)[0]["mass_change"]
        if abs(change) < MATERIAL_MASS_CHANGE:
            return f"{100 * change:+.1f} % is under 3 %"
        return ""

    def remarks(self, basis: IdentifiedBasis, params: dict[str, float]) -> str:
        """Heavier or lighter, by how much, and what it cannot be told from."""
        change = params["mass_change"]
        text = (
            f" The same lift took {100 * abs(change):.0f} % {'more' if change > 0 else 'less'} "
            "motor command (sum of command squared) than on the reference flight, so the "
            f"vehicle is about {100 * abs(change):.0f} % "
            f"{'heavier (a payload, a bigger battery)' if change > 0 else 'lighter'}."
        )
        if "_mass_change_kg" in params:
            text += f" That is {params['_mass_change_kg']:+.2f} kg."
        if basis.samples.voltage_v is None:
            text += (
                " Neither log has the battery voltage, so a battery less charged at take-off "
                "than on the reference day would look the same."
            )
        return text

    def unrevealed_ties(self, basis: IdentifiedBasis) -> list[str]:
        """Without a voltage a less charged battery makes the same offset."""
        return ["battery_sag"] if basis.samples.voltage_v is None else []


@dataclass
class Drag(IdentifiedCandidate):
    """Drag in forward flight: the rotors and body are pushed back in proportion to the
    airspeed, so the vehicle needs more tilt to hold a speed than a drag-free model says."""

    def design(self, basis: IdentifiedBasis, theta: object) -> Design:  # type: ignore[override]
        v = basis.samples.v_body_mps
        return Design(
            [
                {
                    name: basis.pool(name, -v[basis.rows_of[name], k])
                    for k, name in enumerate(("fx", "fy"))
                }
            ]
        )

    def parameters(self, basis, theta, beta, se, theta_se):  # type: ignore[override]
        return {"d_per_s": float(beta[0])}, {"d_per_s": float(se[0])}

    def implausible(self, basis, theta, beta, se):  # type: ignore[override]
        d = float(beta[0])
        if d < MATERIAL_DRAG:
            return f"{d:.3f} m/s^2 per m/s is under {MATERIAL_DRAG:g}"
        return ""

    def remarks(self, basis: IdentifiedBasis, params: dict[str, float]) -> str:
        """The tilt it costs."""
        d = params["d_per_s"]
        return (
            f" {d:.2f} m/s^2 per m/s: "
            f"{np.degrees(np.arctan(d * 5 / constants.g)):.0f} deg more tilt at 5 m/s."
        )


_HINT = (
    "a flight with long hovers at two heights, or a reference flight of the same vehicle, "
    "separates ground effect, a mass change and a battery ramp"
)


def identified_candidates(basis: IdentifiedBasis) -> list[Candidate]:
    """The candidates ``basis`` supports (a motor's only where its position is known, ground
    effect where the flight comes low, a mass change against a reference, drag where the
    flight goes forward)."""
    out: list[Candidate] = []
    if basis.block_rows:
        hint = "a hover with the suspect motor swapped to another arm"
        for j in range(basis.vehicle.motor_count):
            out.append(
                WeakMotor(
                    "weak_motor",
                    f"motor {j + 1}",
                    ("loss",),
                    MOMENT_AXES[0],
                    "time",
                    hint,
                    "motor",
                    motor=j + 1,
                )
            )
    variant = "voltage" if basis.samples.voltage_v is not None else "energy"
    out.append(
        BatterySag(
            "battery_sag",
            variant,
            ("per_state",),
            "thrust",
            "energy" if variant == "energy" else "time",
            _HINT,
            "thrust",
        )
    )
    if basis.has_height:
        out.append(
            GroundEffect("ground_effect", "", ("a_m2",), "thrust", "height", _HINT, "thrust")
        )
    if basis.reference_vehicle is not None:
        out.append(MassChange("mass_change", "", ("b",), "thrust", "time", _HINT, "thrust"))
    if "fx" in basis.channels:
        out.append(
            Drag(
                "drag",
                "",
                ("d_per_s",),
                "fx",
                "speed",
                "a straight fast pass and back shows the drag's sign change",
                "drag",
            )
        )
    return out
