"""The wire format between ground station and vehicle, and the links that carry it.

- :mod:`quadgs.protocol.uplink`: 3-byte packets, the stick and setpoint mappings, the decoder,
  each firmware's reading of a packet;
- :mod:`quadgs.protocol.downlink`: telemetry lines (basic, full with ``#fields`` and ``*HH``),
  formatters byte-identical to the firmware's, the splitter and the parser;
- :mod:`quadgs.protocol.budget`: bytes per second, the divider under 80 % of a baud rate;
- :mod:`quadgs.protocol.recording`: the quadrec/1 CSV recording;
- :mod:`quadgs.protocol.links`: serial (pyserial) and zenoh links behind one interface.

The codecs are pure (no I/O, no threads); only ``links`` does I/O. ``quadgs bridge`` is
:mod:`quadgs.cli.bridge`.
"""
