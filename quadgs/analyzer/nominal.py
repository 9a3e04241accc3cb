"""The nominal model an analysis compares a flight with: one interface, two kinds.

- :class:`ThesisTwin`: the thesis quadrotor of MODEL.md, simulated (``analyzer.model``'s
  replay of the recorded PWM through the twin); for quadrec/1 recordings.
- :class:`quadgs.analyzer.identified.IdentifiedVehicle`: a vehicle identified from its own log
  (or from a reference flight of it); for logs imported from other flight stacks.

Each gives the analysis what its one path needs (:func:`quadgs.analyzer.core.analyze`): the
residual bases of a flight (``basis.channels``, :class:`quadgs.analyzer.model.Channel`: the
recording minus the model's prediction, what :mod:`~quadgs.analyzer.locate` cuts into
windows and :mod:`~quadgs.analyzer.select` fits), the channels located and drawn, the
conditioning variables, the candidate set it supports, and one paragraph for the report.
:func:`nominal_kind` says which one a file gets, so ``quadgs analyze`` stays one command
whatever the log.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from quadgs.simulator.params import NOMINAL, VehicleParams

if TYPE_CHECKING:
    from quadgs.analyzer.effects import Candidate
    from quadgs.analyzer.flight import Flight
    from quadgs.analyzer.model import Basis

THESIS_TWIN = "thesis twin"
IDENTIFIED = "identified from data"


class NominalModel(Protocol):
    """What every nominal model offers the analysis and its report."""

    kind: str
    #: Channels whose residuals are cut into windows, located, explained and drawn.
    main_channels: tuple[str, ...]

    def describe(self) -> str:
        """One paragraph: what the model is and where its numbers come from."""
        ...

    def candidates(self, basis: Any) -> list[Candidate]:
        """The effects this model can be told to lack, on this flight's basis."""
        ...

    def variables(self, basis: Any) -> dict[str, np.ndarray]:
        """Per-row conditioning variables of the windows (:mod:`analyzer.locate`)."""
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
    main_channels = ("z", "p", "q", "r", "az", "heading")

    def basis(self, flight: Flight) -> Basis:
        """The recorded PWM replayed through the twin: the flight's residual bases."""
        from quadgs.analyzer.model import Basis

        return Basis(flight, self.params)

    def candidates(self, basis: Any) -> list[Candidate]:
        """The registry's whole library."""
        from quadgs.analyzer.registry import library

        return library()

    def variables(self, basis: Any) -> dict[str, np.ndarray]:
        """Height, time, energy, velocity, throttle and its rate, tilt, heading."""
        from quadgs.analyzer.locate import conditioning_variables

        return conditioning_variables(basis)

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
