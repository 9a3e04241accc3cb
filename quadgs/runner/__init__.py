"""Batch work across processes or a Dask cluster: the executor and simulation sweeps.

- :mod:`quadgs.runner.executor`: :func:`run_tasks`, one executor for every batch (local process
  pool by default, a Dask distributed cluster with ``cluster=``), retry-once, no task dropped.
- :mod:`quadgs.runner.sweep`: sweep files (scripts x seeds x effect variants), pure.
- :mod:`quadgs.runner.flights`: the sweep's task function and its streaming Parquet table.
"""
