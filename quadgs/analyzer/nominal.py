"""The nominal model an analysis compares a flight with: one interface, two kinds.

- :class:`ThesisTwin`: the thesis quadrotor of MODEL.md, simulated (``analyzer.model``'s
  replay of the recorded PWM through the twin); for quadrec/1 recordings.
- :class:`quadgs.analyzer.identified.IdentifiedVehicle`: a vehicle identified from its own log
  (or from a reference flight of it); for logs imported from other flight stacks.

Both describe themselves in one paragraph for the report, and :func:`nominal_kind` says which
one a file gets, so ``quadgs analyze`` stays one command whatever the log.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Protocol

from quadgs.simulator.params import NOMINAL, VehicleParams

THESIS_TWIN = "thesis twin"
IDENTIFIED = "identified from data"


class NominalModel(Protocol):
    """What every nominal model offers the analysis and its report."""

    kind: str

    def describe(self) -> str:
        """One paragraph: what the model is and where its numbers come from."""
        ...


@dataclass(frozen=True)
class ThesisTwin:
    """The thesis vehicle (MODEL.md) as the nominal model.

    Attributes
    ----------
    params : VehicleParams
        The vehicle's numbers (default: MODEL.md's).
    """

    params: VehicleParams = NOMINAL

    kind = THESIS_TWIN

    def describe(self) -> str:
        """One paragraph for the report."""
        return (
            "Nominal model: the thesis quadrotor's twin (MODEL.md), the recorded PWM replayed "
            "through its motors, rigid body and sensors."
        )


def nominal_kind(path: str | os.PathLike[str]) -> str:
    """Which nominal model a file is analysed against.

    Parameters
    ----------
    path : str or path
        A quadrec/1 recording or a log of another flight stack.

    Returns
    -------
    str
        :data:`THESIS_TWIN` or :data:`IDENTIFIED`.

    Raises
    ------
    quadgs.importers.errors.LogImportError
        For a binary file in no known format, an empty or unreadable file.
    """
    from quadgs.importers.detect import foreign_kind

    return IDENTIFIED if foreign_kind(path) is not None else THESIS_TWIN
