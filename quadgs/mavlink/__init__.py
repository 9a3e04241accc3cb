"""The vehicle as a MAVLink 2 system, for standard ground stations (docs/mavlink.md).

- :mod:`quadgs.mavlink.outgoing` (pure): telemetry and station state -> MAVLink messages.
- :mod:`quadgs.mavlink.incoming` (pure): MAVLink messages -> requests the station may carry
  out, ground stations' heartbeats, the MANUAL_CONTROL climb-rate integration.
- :mod:`quadgs.mavlink.signing` (pure): the signing key and which endpoints need one.
- :mod:`quadgs.mavlink.endpoint`: the pymavlink connection, its threads, and the station.
"""
