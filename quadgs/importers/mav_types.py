"""MAVLink's vehicle types (``MAV_TYPE``) that are multirotors, as the importers read them.

PX4 logs its ``MAV_TYPE`` parameter; a MAVLink telemetry log carries the type in every
HEARTBEAT. Both name the same enum, so one table serves both. A coaxial helicopter (type 3)
is not in it: a swashplate vehicle, described and not judged, as ArduPilot's helicopters are.
"""

from __future__ import annotations

from collections.abc import Mapping

#: MAV_TYPE of multirotors: motor count and frame in words.
MULTIROTOR_TYPES: Mapping[int, tuple[int, str]] = {
    2: (4, "quadrotor"),
    13: (6, "hexarotor"),
    14: (8, "octorotor"),
    15: (3, "tricopter"),
    29: (12, "dodecarotor"),
}
