"""The thesis vehicle as a twin (``docs/model.md``).

- :mod:`quadgs.simulator.params`: every number of the model card (frozen dataclasses).
- :mod:`quadgs.simulator.plant`: rigid body, feet, motors; numba kernels over a flat model vector.
- :mod:`quadgs.simulator.sensors`: ADC counts and compass words with MODEL.md's noise.
- :mod:`quadgs.simulator.effects`: the left-out effects, injectable by id (``ground_effect:k=2``).
- :mod:`quadgs.simulator.firmware`: the flight program of A.4, ``thesis`` and ``v2``.
- :mod:`quadgs.simulator.commands`: CMDS.csv command scripts (times since power-on).
- :mod:`quadgs.simulator.batch`: whole flights in one compiled loop (``simulate``,
  ``simulate_many``).
- :mod:`quadgs.simulator.vehicle`: the same kernels stepped tick by tick (``SimulatedVehicle``).
- :mod:`quadgs.simulator.service`: the live zenoh vehicle (``VehicleService``).
- :mod:`quadgs.simulator.design`: trim, linearization, discretization and LQR.

Nothing is imported here, so ``import simulator.params`` stays cheap. The one thing done on
import is choosing numba's cache directory, below.
"""

import hashlib
import os
import sys
from pathlib import Path


def _numba_cache_dir() -> Path:
    """A numba cache directory keyed on the simulator's sources.

    numba's on-disk cache checks only the timestamp of the file that holds a kernel, not of
    the kernels it calls: after an edit to ``firmware.py`` the cached batch loop in
    ``batch.py`` would go on flying the old firmware. Keying the directory on a hash of every
    source here makes any edit start a fresh cache.
    """
    digest = hashlib.sha256()
    for source in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "quadgs" / f"numba-{digest.hexdigest()[:16]}"


if "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = str(_numba_cache_dir())
    if "numba" in sys.modules:  # numba read its configuration already: tell it too
        sys.modules["numba"].config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
