"""A sweep: many simulated flights from one small file, and the table of their outcomes.

A sweep file (TOML, or the same structure as JSON) names command scripts, seeds and vehicle
variants; every script is flown with every variant and every seed::

    duration_s = 60                      # from power-on [s]
    firmware = "v2"                      # optional, default v2
    commands = ["hover.csv"]             # command scripts, relative to this file
    seeds = 3                            # seeds 0, 1, 2 (or a list: [0, 5, 9])

    [[grid]]                             # every combination of the listed values
    ground_effect = { k = [1.0, 2.0] }
    battery_sag = { rate_per_s = [0.0005, 0.001] }   # with ground_effect: 4 variants

    [[grid]]                             # an empty table: the nominal vehicle

    [[random]]                           # draws with each parameter uniform in [low, high]
    draws = 10
    seed = 7
    mass = { delta_kg = [0.0, 0.2] }
    motor_gain = { motor = [1, 4], scale = [0.9, 1.0] }  # integer bounds: an integer draw

In a ``[[grid]]`` table a parameter is a value or a list of values; in a ``[[random]]`` table a
value or ``[low, high]``. Effect ids and parameters are the simulator's (``quadgs effects``),
checked when the file is read. This module is pure: reading the file is the only I/O.
"""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadgs.effects import make_effect
from quadgs.errors import QuadgsError
from quadgs.protocol.firmwares import FirmwareName
from quadgs.simulator.commands import Command, CommandError, read_commands
from quadgs.simulator.effects import EffectError
from quadgs.simulator.firmware import FIRMWARES

_TOP_KEYS = {"duration_s", "firmware", "commands", "seeds", "grid", "random"}


class SweepError(QuadgsError, ValueError):
    """A sweep file that cannot be read or names something that does not exist."""


@dataclass(frozen=True)
class SweepFlight:
    """One flight of a sweep: picklable, so any worker can fly it.

    Attributes
    ----------
    flight : int
        Position in the sweep (the table's key).
    commands : str
        Path of the command script (for the table; the worker flies ``script``).
    script : tuple of Command
        The script's packets, read once when the sweep is read, so a worker on another host
        needs no copy of the file.
    duration_s : float
        From power-on [s].
    firmware : str
        ``"v2"`` or ``"thesis"``.
    seed : int
        Noise seed.
    effects : tuple of str
        Effect specs (``id:name=value,...``), empty for the nominal vehicle.
    record : str or None
        Where to write the flight's recording, if asked.
    """

    flight: int
    commands: str
    script: tuple[Command, ...]
    duration_s: float
    firmware: FirmwareName
    seed: int
    effects: tuple[str, ...]
    record: str | None = None


@dataclass(frozen=True)
class Sweep:
    """A sweep file, expanded: its flights and the effect parameters they vary."""

    path: Path
    flights: tuple[SweepFlight, ...]
    parameter_columns: tuple[str, ...]


def read_sweep(path: str | Path, record_dir: str | Path | None = None) -> Sweep:
    """Read and expand a sweep file; raise :class:`SweepError` naming the file and the key."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SweepError(f"{path}: cannot read the sweep file: {exc.strerror or exc}") from exc
    try:
        spec = json.loads(raw) if path.suffix == ".json" else tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        kind = "JSON" if path.suffix == ".json" else "TOML"
        raise SweepError(f"{path}: not a {kind} sweep file: {exc}") from exc
    return expand(spec, path, record_dir)


def expand(spec: Mapping[str, Any], path: Path, record_dir: str | Path | None = None) -> Sweep:
    """Expand a parsed sweep into flights (see the module docstring for the keys)."""
    if not isinstance(spec, Mapping):
        raise SweepError(f"{path}: a sweep is a table of keys, got {type(spec).__name__}")
    unknown = sorted(set(spec) - _TOP_KEYS)
    if unknown:
        raise SweepError(f"{path}: unknown key {unknown[0]!r}; known: {sorted(_TOP_KEYS)}")
    duration_s = _duration(spec, path)
    firmware = spec.get("firmware", "v2")
    if firmware not in FIRMWARES:
        raise SweepError(f"{path}: firmware {firmware!r} is not one of {list(FIRMWARES)}")
    scripts = _scripts(spec, path)
    seeds = _seeds(spec.get("seeds", 1), path)
    variants = _variants(spec, path)
    columns = sorted(
        {
            f"{e.split(':')[0]}.{kv.split('=')[0]}"
            for v in variants
            for e in v
            for kv in (e.split(":", 1)[1].split(",") if ":" in e else ())
        }
    )
    flights = []
    for (name, script), variant, seed in itertools.product(scripts, variants, seeds):
        n = len(flights)
        record = None if record_dir is None else str(Path(record_dir) / f"flight{n:05d}.csv")
        flights.append(SweepFlight(n, name, script, duration_s, firmware, seed, variant, record))
    return Sweep(path, tuple(flights), tuple(columns))


def _duration(spec: Mapping[str, Any], path: Path) -> float:
    if "duration_s" not in spec:
        raise SweepError(f"{path}: duration_s is missing (seconds from power-on)")
    d = spec["duration_s"]
    if isinstance(d, bool) or not isinstance(d, int | float) or not math.isfinite(d) or d <= 0:
        raise SweepError(f"{path}: duration_s must be a positive number of seconds, got {d!r}")
    return float(d)


def _scripts(spec: Mapping[str, Any], path: Path) -> list[tuple[str, tuple[Command, ...]]]:
    given = spec.get("commands")
    if isinstance(given, str):
        given = [given]
    if not given or not all(isinstance(s, str) for s in given):
        raise SweepError(f"{path}: commands must name one or more command scripts (CMDS.csv)")
    scripts = []
    for name in given:
        script = path.parent / name
        if not script.is_file():
            raise SweepError(f"{path}: command script {script} does not exist")
        try:
            scripts.append((str(script), read_commands(script)))
        except CommandError as exc:
            raise SweepError(f"{path}: {exc}") from exc
    return scripts


def _seeds(given: Any, path: Path) -> list[int]:
    if isinstance(given, int) and not isinstance(given, bool) and given >= 1:
        return list(range(given))
    if (
        isinstance(given, list)
        and given
        and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in given)
    ):
        return list(given)
    raise SweepError(f"{path}: seeds must be a count (>= 1) or a list of seeds, got {given!r}")


def _variants(spec: Mapping[str, Any], path: Path) -> list[tuple[str, ...]]:
    grid = spec.get("grid", [])
    random = spec.get("random", [])
    if not isinstance(grid, list) or not isinstance(random, list):
        raise SweepError(f"{path}: grid and random are arrays of tables ([[grid]], [[random]])")
    variants: list[tuple[str, ...]] = []
    for i, table in enumerate(grid):
        variants += _grid(_table(table, f"grid {i + 1}", path), f"grid {i + 1}", path)
    for i, table in enumerate(random):
        variants += _random(_table(table, f"random {i + 1}", path), f"random {i + 1}", path)
    return variants or [()]


def _table(table: Any, where: str, path: Path) -> Mapping[str, Any]:
    if not isinstance(table, Mapping):
        raise SweepError(f"{path}: {where} must be a table of effects")
    return table


def _effect_tables(
    table: Mapping[str, Any], where: str, path: Path, skip: Sequence[str] = ()
) -> list[tuple[str, Mapping[str, Any]]]:
    out = []
    for effect_id, params in table.items():
        if effect_id in skip:
            continue
        if params is True:
            params = {}
        if not isinstance(params, Mapping):
            raise SweepError(
                f"{path}: {where}: {effect_id} needs a table of parameters, e.g. "
                f"{effect_id} = {{ name = [1, 2] }} (or {effect_id} = true for its defaults)"
            )
        out.append((effect_id, params))
    return out


def _spec_text(effect_id: str, values: Mapping[str, float], where: str, path: Path) -> str:
    try:
        return make_effect(effect_id, **values).spec()
    except EffectError as exc:
        raise SweepError(f"{path}: {where}: {exc}") from exc


def _grid(table: Mapping[str, Any], where: str, path: Path) -> list[tuple[str, ...]]:
    axes: list[list[tuple[str, dict[str, float]]]] = []
    for effect_id, params in _effect_tables(table, where, path):
        names = list(params)
        lists = [v if isinstance(v, list) else [v] for v in params.values()]
        if any(not v for v in lists):
            raise SweepError(f"{path}: {where}: {effect_id} has a parameter with no values")
        axes.append(
            [(effect_id, dict(zip(names, c, strict=True))) for c in itertools.product(*lists)]
        )
    return [
        tuple(_spec_text(e, v, where, path) for e, v in combo) for combo in itertools.product(*axes)
    ]


def _random(table: Mapping[str, Any], where: str, path: Path) -> list[tuple[str, ...]]:
    draws = table.get("draws")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise SweepError(f"{path}: {where}: draws must be a count >= 1, got {draws!r}")
    seed = table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise SweepError(f"{path}: {where}: seed must be an integer, got {seed!r}")
    rng = np.random.default_rng(seed)
    effects = _effect_tables(table, where, path, skip=("draws", "seed"))
    out = []
    for _ in range(draws):
        variant = []
        for effect_id, params in effects:
            values = {
                name: _draw(rng, bound, f"{where}: {effect_id}.{name}", path)
                for name, bound in params.items()
            }
            variant.append(_spec_text(effect_id, values, where, path))
        out.append(tuple(variant))
    return out


def _draw(rng: np.random.Generator, bound: Any, where: str, path: Path) -> float:
    if not isinstance(bound, list):
        return bound
    if len(bound) != 2 or not all(isinstance(b, int | float) for b in bound) or bound[0] > bound[1]:
        raise SweepError(f"{path}: {where} must be a value or [low, high], got {bound!r}")
    low, high = bound
    if isinstance(low, int) and isinstance(high, int):
        return int(rng.integers(low, high + 1))
    return float(rng.uniform(low, high))
