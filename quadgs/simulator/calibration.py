"""The calibrated twin: an analysis's findings applied to the simulator as effects.

``quadgs analyze REC.csv --json analysis.json`` names what the nominal model left out, with
fitted parameters; ``--calibration analysis.json`` (``quadgs simulate``, ``quadgs vehicle``
and the dashboard's built-in vehicle) injects each finding into the simulated vehicle as
the effect of the same id with those parameters (:func:`make_effect`), so that the twin flies
like the recorded vehicle. A finding gives only the parameters it fitted; the others are
set to their neutral value (each definition's ``neutral``), never to the effect's default
magnitude.

This module reads the effect registry (:mod:`quadgs.effects`) to turn an id into an effect,
so it sits above that package, not with the rest of the simulator (tests/test_layering.py).

The analysis says what it was made against (:func:`provenance`): the recording's vehicle id
and firmware, and the id of the nominal model (:func:`model_id`). A calibration is refused,
with one line naming the file, when the file is not a ``quadrec-analysis/1`` object, when it
was made on another firmware than the twin runs, against another nominal vehicle, or when
one of its findings is not an effect this simulator can inject.

:func:`calibration_effects` is pure; :func:`read_calibration` reads the file.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from quadgs.effects import REGISTRY, make_effect, parse_effects
from quadgs.errors import QuadgsError
from quadgs.protocol.firmwares import FirmwareName
from quadgs.simulator.effects import Effect, EffectError
from quadgs.simulator.params import NOMINAL, VehicleParams

ANALYSIS_FORMAT = "quadrec-analysis/1"
#: The firmware an analysis was made on -> the twins it calibrates (``avr`` runs the v2
#: sketch itself in simavr).
CALIBRATES: Mapping[str, tuple[str, ...]] = {"v2": ("v2", "avr"), "thesis": ("thesis",)}


class CalibrationError(QuadgsError, ValueError):
    """An analysis that cannot calibrate this twin; the message names the file."""


@dataclass(frozen=True)
class Calibration:
    """The effects an analysis puts into the twin.

    Attributes
    ----------
    source : str
        The analysis file (or a name for it).
    recording : str
        The recording the analysis was made on.
    firmware : str
        That recording's firmware.
    effects : tuple of Effect
        One per finding, in the analysis's order.
    """

    source: str
    recording: str
    firmware: FirmwareName
    effects: tuple[Effect, ...]

    def describe(self) -> str:
        """One line: the file and the effects it applies."""
        applied = ", ".join(e.spec() for e in self.effects) or "no effects (nothing found)"
        return f"calibrated from {self.source} ({self.recording}): {applied}"


def model_id(params: VehicleParams = NOMINAL) -> str:
    """A short fingerprint of a nominal vehicle (every parameter, in order).

    Two analyses with the same id were made against the same nominal model; a twin with
    another id would add the findings to a different vehicle.
    """
    return hashlib.sha256(repr(params).encode()).hexdigest()[:16]


def provenance(meta: Mapping[str, str], params: VehicleParams = NOMINAL) -> dict[str, str]:
    """The keys an analysis JSON carries beside RECORDING.md's: what it was made against.

    Parameters
    ----------
    meta : mapping
        The recording's ``# key: value`` comments (``vehicle``, ``firmware``).
    params : VehicleParams
        The nominal vehicle the analysis compared the recording with.

    Returns
    -------
    dict
        ``vehicle``, ``firmware`` (as the recording says; ``""`` when it does not) and
        ``model_id``.
    """
    return {
        "vehicle": str(meta.get("vehicle", "")),
        "firmware": str(meta.get("firmware", "")),
        "model_id": model_id(params),
    }


def finding_effect(finding: Mapping[str, object]) -> Effect:
    """The simulator effect of one finding: its id, its fitted parameters, the rest neutral.

    Raises
    ------
    EffectError
        For an id the simulator does not know, or a parameter it refuses.
    """
    effect_id = str(finding.get("effect", ""))
    definition = REGISTRY.get(effect_id)
    if definition is None:
        raise EffectError(f"effect {effect_id!r} is not one this simulator can inject")
    fitted = finding.get("parameters") or {}
    if not isinstance(fitted, Mapping):
        raise EffectError(f"effect {effect_id!r}: parameters must be an object")
    params = {**definition.neutral, **fitted}
    return make_effect(effect_id, **params)


def calibration_effects(
    analysis: object,
    firmware: FirmwareName,
    params: VehicleParams = NOMINAL,
    source: str = "analysis",
) -> Calibration:
    """Check an analysis against the twin and turn its findings into effects (pure).

    Parameters
    ----------
    analysis : object
        The parsed JSON.
    firmware : str
        The twin's firmware (``v2``, ``thesis`` or ``avr``).
    params : VehicleParams
        The twin's nominal vehicle.
    source : str
        The file's name, for messages.

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError
        For anything but a ``quadrec-analysis/1`` object made on this firmware against this
        nominal vehicle whose findings are all effects of this simulator.
    """
    if not isinstance(analysis, Mapping) or analysis.get("format") != ANALYSIS_FORMAT:
        got = analysis.get("format") if isinstance(analysis, Mapping) else type(analysis).__name__
        raise CalibrationError(
            f"{source}: not an analysis (format {got!r}, expected {ANALYSIS_FORMAT!r}; "
            "write one with quadgs analyze REC.csv --json OUT.json)"
        )
    made_on = str(analysis.get("firmware") or "")
    if made_on not in CALIBRATES:
        raise CalibrationError(
            f"{source}: the analysis does not say which firmware its recording ran "
            f"(firmware {made_on!r}); analyze the recording again with this version"
        )
    if firmware not in CALIBRATES[made_on]:
        raise CalibrationError(
            f"{source}: made on a {made_on} recording; it cannot calibrate a {firmware} twin "
            f"(use --firmware {CALIBRATES[made_on][0]})"
        )
    theirs, ours = str(analysis.get("model_id") or ""), model_id(params)
    if theirs != ours:
        raise CalibrationError(
            f"{source}: made against another nominal vehicle (model {theirs or 'not given'}, "
            f"this twin is {ours}); its findings are differences from that vehicle"
        )
    findings = analysis.get("findings")
    if not isinstance(findings, Sequence) or isinstance(findings, str):
        raise CalibrationError(f"{source}: 'findings' must be a list")
    effects = []
    for k, finding in enumerate(findings, start=1):
        if not isinstance(finding, Mapping):
            raise CalibrationError(f"{source}: finding {k} is not an object")
        try:
            effects.append(finding_effect(finding))
        except EffectError as error:
            raise CalibrationError(f"{source}: finding {k}: {error}") from None
    return Calibration(source, str(analysis.get("recording", "")), made_on, tuple(effects))


def read_calibration(
    path: str | os.PathLike[str], firmware: FirmwareName, params: VehicleParams = NOMINAL
) -> Calibration:
    """:func:`calibration_effects` of an analysis file.

    Raises
    ------
    CalibrationError
        Also for a file that cannot be read or is not JSON.
    """
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise CalibrationError(f"{name}: cannot read it ({error.strerror or error})") from None
    except UnicodeDecodeError:
        raise CalibrationError(f"{name}: not a text file (expected analysis JSON)") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise CalibrationError(
            f"{name}:{error.lineno}: not JSON ({error.msg}); expected {ANALYSIS_FORMAT}"
        ) from None
    return calibration_effects(data, firmware, params, source=name)


def add_calibration_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--calibration ANALYSIS.json`` (the commands that start a simulated vehicle)."""
    parser.add_argument(
        "--calibration",
        metavar="ANALYSIS.json",
        help="fly the twin with an analysis's findings as effects (quadgs analyze --json), "
        "so it flies like the recorded vehicle; --effect adds to them",
    )


def twin_effects(args: argparse.Namespace, firmware: FirmwareName) -> tuple[Effect, ...]:
    """The effects of the ``--calibration`` and ``--effect`` flags, in that order."""
    effects: tuple[Effect, ...] = ()
    if getattr(args, "calibration", None):
        effects = read_calibration(args.calibration, firmware).effects
    return effects + parse_effects(args.effect)
