"""A simulated multirotor flight as the text of a research stack's bracket-prefixed log.

The layout is the one of the X8 research stack's logs that quadgs imports: every line is
``[wall clock] [thread] [tag] [id] [sequence] v1, v2, ...`` and the first line of a tag holds
the column names with their units. The column names are that stack's, so the same importer
reads the simulated and the real logs; the frame token names the motor count. Pure: returns
text, the caller writes the file.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from quadgs.simulator.multirotor import MultirotorFlight

FRAME_TOKENS = {4: "QUADCOPTER", 6: "HEXACOPTER", 8: "OCTOCOPTER"}

#: (header name with unit, flight column) of the non-motor columns, in the file's order.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("Position x [m]", "x"),
    ("Position y [m]", "y"),
    ("Position z [m]", "z"),
    ("Quaternion q0 [-]", "q0"),
    ("Quaternion q1 [-]", "q1"),
    ("Quaternion q2 [-]", "q2"),
    ("Quaternion q3 [-]", "q3"),
    ("Velocity x [m/s]", "vx"),
    ("Velocity y [m/s]", "vy"),
    ("Velocity z [m/s]", "vz"),
    ("Angular velocity x [rad/s]", "p"),
    ("Angular velocity y [rad/s]", "q"),
    ("Angular velocity z [rad/s]", "r"),
    ("Roll desired [rad]", "roll_sp"),
    ("Pitch desired [rad]", "pitch_sp"),
    ("User-defined yaw [rad]", "yaw_sp"),
    ("Accelerometer x [m/s^2]", "ax"),
    ("Accelerometer y [m/s^2]", "ay"),
    ("Accelerometer z [m/s^2]", "az"),
    ("Battery voltage [V]", "voltage"),
)


def bracket_lines(flight: MultirotorFlight, start_unix_s: float = 1.7e9) -> Iterator[str]:
    """The log's lines (with their newline), header first.

    Parameters
    ----------
    flight : MultirotorFlight
        The simulated flight.
    start_unix_s : float
        Wall-clock time of the first sample [s since 1970], for the bracket prefix.

    Yields
    ------
    str
    """
    M = flight.motor_command.shape[1]
    token = FRAME_TOKENS[M]
    names = [
        "Current time [s]",
        *(h for h, _ in COLUMNS),
        *(f"Thrust motors normalized {token} T{i + 1} [-]" for i in range(M)),
    ]
    data = np.column_stack(
        [
            flight.t_s + 0.05,
            *(flight.columns[c] for _, c in COLUMNS),
            flight.motor_command,
        ]
    )

    def prefix(k: int, t_s: float) -> str:
        whole = int(start_unix_s + t_s)
        micro = round((start_unix_s + t_s - whole) * 1e6) % 1000000
        return f"[{whole}.{micro:06d}] [0x7f00] [LogDataTag] [0x21f9] [{k}] "

    yield prefix(1, 0.0) + ", ".join(names) + ", \n"
    for k, row in enumerate(data):
        yield prefix(k + 2, float(row[0])) + ", ".join(f"{v:.6g}" for v in row) + ", \n"
