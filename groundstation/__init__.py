"""The ground station: fly one vehicle from a browser (viser), record and replay its flights.

- :mod:`groundstation.control`: what is sent when (pure): sending policy per firmware, ARM
  rules, KILL re-sent until telemetry shows the motors stopped, which tab is the pilot.
- :mod:`groundstation.station`: a link, the telemetry parser, state and the recorder.
- :mod:`groundstation.recorder`, :mod:`groundstation.replay`: quadrec/1 files in and out.
- :mod:`groundstation.app`: the page; :mod:`groundstation.session` assembles everything;
  :mod:`groundstation.cli` is ``quadgs`` with no command.
"""
