"""Reproduce the thesis: its tables regenerated from the project's model, its estimators.

- :mod:`quadgs.reproduce.thesis_values`: the published numbers, each with its table or equation.
- :mod:`quadgs.reproduce.scenario`: the chapter-8/9 closed-loop flight and its sensor readings.
- :mod:`quadgs.reproduce.estimators`: the seven chapter-9 attitude estimators behind one interface
  (``Estimator.update(SensorSample) -> Attitude``) and ``run_estimator(name, recording)``
  for any full-profile recording (the dashboard's replay overlays its result).
- :mod:`quadgs.reproduce.results`: every table with the project's value beside the thesis's.
- :mod:`quadgs.reproduce.report`: figures 8.5, 9.3, 9.4, 9.8 and 10.5 as PNG.
- :mod:`quadgs.cli.reproduce`: ``quadgs reproduce``.
"""
