"""The thesis vehicle as a twin (``shared/spec/MODEL.md``).

- :mod:`simulator.params`: every number of the model card (frozen dataclasses).
- :mod:`simulator.plant`: rigid body, feet, motors; numba kernels over a flat model vector.
- :mod:`simulator.sensors`: ADC counts and compass words with MODEL.md's noise.
- :mod:`simulator.effects`: the left-out effects, injectable by id (``ground_effect:k=2``).
- :mod:`simulator.firmware`: the flight program of A.4, ``thesis`` and ``v2``.
- :mod:`simulator.commands`: CMDS.csv command scripts (times since power-on).
- :mod:`simulator.batch`: whole flights in one compiled loop (``simulate``, ``simulate_many``).
- :mod:`simulator.vehicle`: the same kernels stepped tick by tick (``SimulatedVehicle``).
- :mod:`simulator.service`: the live zenoh vehicle (``VehicleService``).
- :mod:`simulator.design`: trim, linearization, discretization and LQR.

Nothing is imported here, so ``import simulator.params`` stays cheap.
"""
