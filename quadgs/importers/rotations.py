"""Attitude conversions for the importers: one quaternion order (scalar first, body to NED).

:mod:`quadgs.importers.table` keeps attitude as scalar-first quaternions rotating body (FRD)
vectors into NED; logs that give Euler angles or other orders are converted here only.
"""

from __future__ import annotations

import numpy as np


def quat_to_euler_rad(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles of scalar-first quaternions.

    Parameters
    ----------
    q : numpy.ndarray
        ``(n, 4)`` quaternions ``[w, x, y, z]``, body to NED (need not be unit).

    Returns
    -------
    numpy.ndarray
        ``(n, 3)`` roll, pitch, yaw [rad].
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=1)


def euler_to_quat(euler_rad: np.ndarray) -> np.ndarray:
    """Scalar-first quaternions of ZYX Euler angles.

    Parameters
    ----------
    euler_rad : numpy.ndarray
        ``(n, 3)`` roll, pitch, yaw [rad].

    Returns
    -------
    numpy.ndarray
        ``(n, 4)`` unit quaternions ``[w, x, y, z]``, body to NED.
    """
    e = np.asarray(euler_rad, dtype=float)
    cr, sr = np.cos(e[:, 0] / 2), np.sin(e[:, 0] / 2)
    cp, sp = np.cos(e[:, 1] / 2), np.sin(e[:, 1] / 2)
    cy, sy = np.cos(e[:, 2] / 2), np.sin(e[:, 2] / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=1,
    )
