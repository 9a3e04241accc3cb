"""Closed-loop replay: the simulator flies the recorded setpoints with its own firmware.

The recording's setpoints (``phi_ref``, ``theta_ref``, ``z_ref``) and arming are turned back
into the station's 20 Hz packet stream; the simulator flies it once with the nominal model
(the nominal twin) and once with the findings as effects (the calibrated twin, the effects
``quadgs simulate --calibration`` would inject: :mod:`quadgs.simulator.calibration`). Height,
roll, pitch and the mean PWM (the thrust the loop needed) are compared with the recording:
the before/after picture of the findings. An open-loop airframe cannot be scored on a free
replay sample by sample (it drifts), but the loop holds the closed-loop replay to the
setpoints, so the RMS difference of each trace over the airborne ticks is a fair figure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.flight import Flight
from quadgs.protocol.uplink import (
    MOTORS_ARM,
    Var,
    height_ref_to_value,
    pitch_ref_to_value,
    roll_ref_to_value,
)

SEND_PERIOD_S = 0.05


#: The compared traces: name -> (what, unit, the RMS key of the summary).
TRACES = {
    "z": ("height", "m", "height_rms_difference_m"),
    "phi": ("roll", "deg", "roll_rms_difference_deg"),
    "theta": ("pitch", "deg", "pitch_rms_difference_deg"),
}


@dataclass
class ClosedLoop:
    """Recording against the nominal and the calibrated (``corrected``) twin.

    Traces by name: ``z`` [m], ``phi`` and ``theta`` [deg], ``pwm`` (mean of the four) [us],
    each at the recording's ticks.
    """

    t_s: np.ndarray
    recorded: dict[str, np.ndarray]
    nominal: dict[str, np.ndarray]
    corrected: dict[str, np.ndarray] | None
    effects: list[str]

    def airborne(self, sim: dict[str, np.ndarray]) -> np.ndarray:
        """Ticks where both the recording and ``sim`` are off the floor."""
        return (self.recorded["z"] > 0.1) & (sim["z"] > 0.1)

    def rms(self, sim: dict[str, np.ndarray], name: str) -> float:
        """RMS difference of trace ``name`` between ``sim`` and the recording, airborne."""
        ok = self.airborne(sim)
        return float(np.sqrt(np.mean((sim[name][ok] - self.recorded[name][ok]) ** 2)))

    def summary(self) -> dict[str, object]:
        """Mean PWM difference and the RMS differences of height, roll and pitch against the
        recording, over the airborne ticks, per twin."""
        out: dict[str, object] = {"effects": self.effects}
        for name, sim in (("nominal", self.nominal), ("corrected", self.corrected)):
            if sim is None:
                continue
            ok = self.airborne(sim)
            if ok.sum() < 50:
                continue
            entry = {
                "mean_pwm_difference_us": float(
                    np.mean(sim["pwm"][ok]) - np.mean(self.recorded["pwm"][ok])
                )
            }
            entry.update({key: self.rms(sim, trace) for trace, (_, _, key) in TRACES.items()})
            out[name] = entry
        return out


def commands_from_flight(flight: Flight) -> list[tuple[float, int, int]]:
    """The station's packets that would have produced the recording's setpoints."""
    col = flight.col
    t = flight.t_s
    armed = col["armed"] > 0.5
    cmds: list[tuple[float, int, int]] = []
    rising = np.flatnonzero(np.diff(armed.astype(int)) > 0) + 1
    if armed[0]:
        rising = np.concatenate([[0], rising])
    for k in rising:
        t_arm = max(float(t[k]) - 0.04, 0.0)
        cmds.append((max(t_arm - 0.05, 0.0), int(Var.HEIGHT), height_ref_to_value(0.0)))
        cmds.append((t_arm, int(Var.MOTORS), MOTORS_ARM))
    counter = 0
    for ts in np.arange(t[0], t[-1], SEND_PERIOD_S):
        k = int(np.searchsorted(t, ts + 0.02))
        k = min(k, len(t) - 1)
        if not armed[k]:
            continue
        cmds.append((float(ts), int(Var.ROLL), roll_ref_to_value(float(col["phi_ref"][k]))))
        cmds.append((float(ts), int(Var.PITCH), pitch_ref_to_value(float(col["theta_ref"][k]))))
        height = float(np.clip(col["z_ref"][k], 0.0, 1.0))
        cmds.append((float(ts), int(Var.HEIGHT), height_ref_to_value(height)))
        cmds.append((float(ts), int(Var.HEARTBEAT), counter % 255))
        counter += 1
    return cmds


def _traces(result: object, t_ms: np.ndarray) -> dict[str, np.ndarray]:
    tel = result.telemetry  # type: ignore[attr-defined]
    sim_t = tel["t_ms"]
    ok = np.isfinite(sim_t) & np.isfinite(tel["pwm1"])
    sim_t = sim_t[ok]
    idx = np.clip(np.searchsorted(sim_t, t_ms), 0, len(sim_t) - 1)
    pwm = np.mean([tel[f"pwm{i}"][ok] for i in range(1, 5)], axis=0)
    out = {"z": tel["z"][ok][idx], "pwm": pwm[idx]}
    for name in ("phi", "theta"):
        out[name] = np.degrees(tel[name][ok][idx])
    return out


def calibrated_specs(specs: list[str]) -> list[str]:
    """The findings' simulator specs as ``--calibration`` injects them: the parameters a
    finding did not fit at their neutral value, not at the effect's default magnitude."""
    from quadgs.simulator.calibration import finding_effect

    out = []
    for spec in specs:
        effect_id, _, tail = spec.partition(":")
        given = dict(pair.split("=", 1) for pair in tail.split(",") if pair)
        out.append(finding_effect({"effect": effect_id, "parameters": given}).spec())
    return out


#: Noise seed of the replays. Not 0: a recording made by this project's simulator with its
#: default seed would otherwise be matched sample by sample, a picture no real flight gets.
REPLAY_SEED = 7919


def closed_loop_replay(
    flight: Flight, effects: list[str], seed: int = REPLAY_SEED
) -> ClosedLoop | None:
    """Fly the recorded setpoints nominally and with ``effects`` (the findings' simulator
    specs, completed by :func:`calibrated_specs`).

    Returns None when the recording's setpoints cannot be flown (the simulator refuses the
    effects or the commands).
    """
    from quadgs.effects import parse_effects
    from quadgs.errors import QuadgsError
    from quadgs.simulator.batch import simulate

    cmds = commands_from_flight(flight)
    duration = float(flight.t_s[-1]) + 0.05
    try:
        effects = calibrated_specs(effects)
        nominal = simulate(cmds, duration, seed=seed)
        corrected = (
            simulate(cmds, duration, seed=seed, effects=parse_effects(effects)) if effects else None
        )
    except QuadgsError:
        return None
    col = flight.col
    recorded = {
        "z": col["z"],
        "phi": np.degrees(col["phi"]),
        "theta": np.degrees(col["theta"]),
        "pwm": flight.pwm_us.mean(axis=1),
    }
    return ClosedLoop(
        flight.t_s,
        recorded,
        _traces(nominal, flight.t_ms),
        _traces(corrected, flight.t_ms) if corrected is not None else None,
        effects,
    )
