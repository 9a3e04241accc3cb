"""The ground station: fly one vehicle from a browser (viser), record and replay its flights.

- :mod:`quadgs.groundstation.control`: what is sent when (pure): sending policy per firmware, ARM
  rules, KILL re-sent until telemetry shows the motors stopped, which tab is the pilot.
- :mod:`quadgs.groundstation.station`: a link, the telemetry parser, state and the recorder.
- :mod:`quadgs.groundstation.recorder`, :mod:`quadgs.groundstation.replay`: quadrec/1 files
  in and out.
- :mod:`quadgs.groundstation.app`: the page's server; one browser tab is
  :mod:`~quadgs.groundstation.view`, built from :mod:`~quadgs.groundstation.controls`,
  :mod:`~quadgs.groundstation.tabs`, :mod:`~quadgs.groundstation.plots`,
  :mod:`~quadgs.groundstation.scene` and :mod:`~quadgs.groundstation.readouts`.
- :mod:`quadgs.groundstation.session` assembles everything; :mod:`quadgs.cli.dashboard` is
  ``quadgs`` with no command.
"""
