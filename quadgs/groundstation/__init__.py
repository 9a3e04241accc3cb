"""The ground station: fly one vehicle from a browser (viser), record and replay its flights.

- :mod:`quadgs.groundstation.control`: what is sent when (pure): sending policy per firmware, ARM
  rules, KILL re-sent until telemetry shows the motors stopped, which tab is the pilot.
- :mod:`quadgs.groundstation.station`: a link, the telemetry parser, state and the recorder.
- :mod:`quadgs.groundstation.recorder`, :mod:`quadgs.groundstation.replay`: quadrec/1 files
  in and out.
- :mod:`quadgs.groundstation.app`: the page; :mod:`quadgs.groundstation.session` assembles
  everything; :mod:`quadgs.cli.dashboard` is ``quadgs`` with no command.
"""
