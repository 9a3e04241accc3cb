"""The dashboard's 3D view: the vehicle at its estimated attitude and height.

The scene is Z up (north, west, up); the spec's frames are NED/FRD, converted in one place,
:func:`euler_ned_to_viser_wxyz` (and :func:`ned_to_scene` for positions). The default
environment map and shadows are off: in software WebGL they froze the page for seconds
(``shared/notes/viser.md``).

The vehicle's telemetry has no horizontal position; a simulated vehicle's ground truth does.
With truth the view follows the vehicle's true north and east position: the vehicle stays
where the camera looks while the floor grid and a trail move under it. The trail is the last
:data:`TRAIL_S` of the true path, always :data:`TRAIL_POINTS` points (one fixed-size line,
redrawn at :data:`TRAIL_HZ`; between redraws only its offset moves and one short segment
joins its newest point to the vehicle, so the page's frame rate does not depend on the flight).
"""

from __future__ import annotations

import math

import numpy as np

from quadgs.simulator.params import NOMINAL

#: The floor grid's cell [m]; it moves by less than one cell as the vehicle travels.
GRID_CELL_M = 0.5
#: The floor grid's half width [m] (it spans twice this each way).
GRID_HALF_M = 2.0
GRID_COLOUR = (170, 170, 170)
#: Radius of the height reference's ring [m].
HREF_RING_M = 0.42
#: The trail shows this much of the vehicle's true path [s].
TRAIL_S = 10.0
#: Points of the trail's line, whatever the telemetry rate.
TRAIL_POINTS = 80
#: The trail is redrawn at most this often [Hz] (the vehicle itself at the push rate).
TRAIL_HZ = 5.0
TRAIL_COLOUR = (44, 160, 44)


def ned_to_scene(north_m: np.ndarray, east_m: np.ndarray, up_m: np.ndarray) -> np.ndarray:
    """Points of the scene (north, west, up) [m] from north, east and height [m]; shape (n, 3)."""
    return np.stack([np.asarray(north_m), -np.asarray(east_m), np.asarray(up_m)], axis=-1)


def trail_points(
    t_s: np.ndarray,
    north_m: np.ndarray,
    east_m: np.ndarray,
    height_m: np.ndarray,
    span_s: float = TRAIL_S,
    points: int = TRAIL_POINTS,
) -> np.ndarray | None:
    """The last ``span_s`` [s] of a path, resampled to ``points`` scene points, oldest first.

    Parameters
    ----------
    t_s : numpy.ndarray
        Sample times [s], not decreasing (any origin).
    north_m, east_m, height_m : numpy.ndarray
        Position [m] at those times; rows with any NaN are left out.
    span_s : float
        How much of the path [s].
    points : int
        Points returned (at least 2), evenly spaced in time.

    Returns
    -------
    numpy.ndarray or None
        Shape ``(points, 3)`` in the scene's frame; None with fewer than two usable samples.
    """
    t_s = np.asarray(t_s, dtype=float)
    good = np.isfinite(t_s) & np.isfinite(north_m) & np.isfinite(east_m) & np.isfinite(height_m)
    if np.count_nonzero(good) < 2:
        return None
    t = t_s[good]
    grid = np.linspace(max(t[0], t[-1] - span_s), t[-1], points)
    return ned_to_scene(
        np.interp(grid, t, np.asarray(north_m)[good]),
        np.interp(grid, t, np.asarray(east_m)[good]),
        np.interp(grid, t, np.asarray(height_m)[good]),
    )


def floor_segments(half_m: float = GRID_HALF_M, cell_m: float = GRID_CELL_M) -> np.ndarray:
    """The floor grid as line segments in the scene's z = 0 plane, shape ``(n, 2, 3)`` [m].

    Lines rather than viser's shader grid: the shader shades every pixel the floor covers at
    every frame, and in software rendering it was the largest part of the 3D view's frame
    (benchmarks/bench_gs_instruments.py); lines cost only their own pixels.
    """
    ticks = np.arange(-half_m, half_m + cell_m / 2, cell_m)
    ones = np.ones_like(ticks)
    along_x = np.stack(
        [
            np.stack([ticks, -half_m * ones, 0 * ones], -1),
            np.stack([ticks, half_m * ones, 0 * ones], -1),
        ],
        axis=1,
    )
    along_y = along_x[:, :, [1, 0, 2]]
    return np.concatenate([along_x, along_y])


def euler_ned_to_viser_wxyz(phi_rad: float, theta_rad: float, psi_rad: float) -> np.ndarray:
    """Attitude for viser's Z-up scene from NED/FRD Euler angles (ZYX).

    The scene's axes are north, west, up; the body's drawn axes forward, left, up. Both differ
    from NED/FRD by a half turn about x, so the body-to-world quaternion is conjugated by it:
    ``(w, x, y, z) -> (w, x, -y, -z)``.

    Parameters
    ----------
    phi_rad, theta_rad, psi_rad : float
        Roll, pitch, yaw [rad] (MODEL.md).

    Returns
    -------
    numpy.ndarray
        ``wxyz``, scalar first, unit norm.
    """
    cr, sr = math.cos(phi_rad / 2), math.sin(phi_rad / 2)
    cp, sp = math.cos(theta_rad / 2), math.sin(theta_rad / 2)
    cy, sy = math.cos(psi_rad / 2), math.sin(psi_rad / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return np.array([w, x, -y, -z])


def _add_vehicle(scene, name: str, opacity: float | None, colour: tuple[int, int, int]):
    """A quadrotor of boxes and discs under frame ``name``: arms, rotors, hub."""
    arm_m = NOMINAL.body.arm_m
    frame = scene.add_frame(name, show_axes=False)
    for i, (dx, dy) in enumerate(((1, 0), (0, 1), (-1, 0), (0, -1))):
        # M1 front (+x), M2 left (+y in the drawn frame), M3 back, M4 right.
        front = i == 0
        scene.add_box(
            f"{name}/arm{i + 1}",
            dimensions=(arm_m, 0.025, 0.02) if dx else (0.025, arm_m, 0.02),
            position=(dx * arm_m / 2, dy * arm_m / 2, 0.0),
            color=(215, 38, 61) if front else colour,
            opacity=opacity,
            cast_shadow=False,
            receive_shadow=False,
        )
        scene.add_cylinder(
            f"{name}/rotor{i + 1}",
            radius=NOMINAL.rotor.radius_m,
            height=0.006,
            position=(dx * arm_m, dy * arm_m, 0.03),
            color=(120, 170, 230) if opacity is None else colour,
            opacity=0.55 if opacity is None else opacity,
            cast_shadow=False,
            receive_shadow=False,
        )
    scene.add_box(
        f"{name}/hub",
        dimensions=(0.12, 0.12, 0.05),
        color=colour,
        opacity=opacity,
        cast_shadow=False,
        receive_shadow=False,
    )
    return frame


def _finite_or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default


class VehicleScene:
    """One tab's 3D view: body, optional truth ghost, height-reference ring and height pole.

    Parameters
    ----------
    scene : viser scene API
        The tab's ``client.scene``.
    truth : bool
        The vehicle is simulated: draw a translucent ghost at its true attitude, place both
        at the true horizontal position and draw the trail.
    """

    def __init__(self, scene, truth: bool) -> None:
        scene.configure_environment_map(hdri=None)
        scene.configure_default_lights(cast_shadow=False)
        self.floor = scene.add_line_segments(
            "/floor", points=floor_segments(), colors=GRID_COLOUR, line_width=1.0
        )
        self.body = _add_vehicle(scene, "/vehicle", opacity=None, colour=(60, 64, 72))
        self.ghost = (
            _add_vehicle(scene, "/truth", opacity=0.35, colour=(44, 160, 44)) if truth else None
        )
        angle = np.linspace(0.0, 2 * math.pi, 49)
        ring = HREF_RING_M * np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], 1)
        self.href = scene.add_line_segments(
            "/href",
            points=np.stack([ring[:-1], ring[1:]], 1),
            colors=(255, 127, 14),
            line_width=3.0,
        )
        self.pole = scene.add_line_segments(
            "/pole",
            points=np.zeros((1, 2, 3)),
            colors=(120, 120, 120),
            line_width=2.0,
        )
        self.trail = None
        self.trail_head = None
        self._trail_end = np.zeros(3)  # the trail's newest point, in the scene [m]
        self._trail_due_s = -math.inf
        if truth:
            self.trail = scene.add_line_segments(
                "/trail",
                points=np.zeros((TRAIL_POINTS - 1, 2, 3)),
                colors=TRAIL_COLOUR,
                line_width=2.5,
            )
            self.trail_head = scene.add_line_segments(
                "/trail_head", points=np.zeros((1, 2, 3)), colors=TRAIL_COLOUR, line_width=2.5
            )
            self.trail.visible = self.trail_head.visible = False

    def show_trail(self, t_s: np.ndarray, columns: dict[str, np.ndarray], now_s: float) -> None:
        """Redraw the trail from a telemetry window (times ``t_s`` [s]) if it is due."""
        if self.trail is None or now_s < self._trail_due_s:
            return
        self._trail_due_s = now_s + 1.0 / TRAIL_HZ
        empty = np.full(len(t_s), np.nan)
        path = trail_points(
            t_s,
            columns.get("true_x", empty),
            columns.get("true_y", empty),
            columns.get("true_h", empty),
        )
        self.trail.visible = self.trail_head.visible = path is not None
        if path is not None:
            self.trail.points = np.stack([path[:-1], path[1:]], axis=1)
            self._trail_end = path[-1]

    def show(self, latest: dict[str, float]) -> None:
        """Pose everything from the newest row (NaN or missing fields: level, on the floor)."""
        phi = _finite_or(latest.get("phi", math.nan), 0.0)
        theta = _finite_or(latest.get("theta", math.nan), 0.0)
        psi = _finite_or(latest.get("psi", math.nan), 0.0)
        z = _finite_or(latest.get("z", math.nan), 0.0)
        self.body.wxyz = euler_ned_to_viser_wxyz(phi, theta, psi)
        self.body.position = (0.0, 0.0, z)
        self.pole.points = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, z]]])
        z_ref = latest.get("z_ref", math.nan)
        self.href.visible = math.isfinite(z_ref)
        if math.isfinite(z_ref):
            self.href.position = (0.0, 0.0, z_ref)
        if self.trail is not None:
            # Telemetry has no horizontal position; truth has: the world moves under the
            # vehicle, so it never flies out of the camera's view.
            north, west, up = ned_to_scene(
                _finite_or(latest.get("true_x", math.nan), 0.0),
                _finite_or(latest.get("true_y", math.nan), 0.0),
                _finite_or(latest.get("true_h", math.nan), z),
            )
            self.trail.position = (-north, -west, 0.0)
            end = self._trail_end - (north, west, 0.0)
            self.trail_head.points = np.array([[end, [0.0, 0.0, up]]])
            self.floor.position = (-(north % GRID_CELL_M), -(west % GRID_CELL_M), 0.0)
        if self.ghost is not None:
            t_phi = latest.get("true_phi", math.nan)
            self.ghost.visible = math.isfinite(t_phi)
            if math.isfinite(t_phi):
                self.ghost.wxyz = euler_ned_to_viser_wxyz(
                    t_phi,
                    _finite_or(latest.get("true_theta", math.nan), 0.0),
                    _finite_or(latest.get("true_psi", math.nan), 0.0),
                )
                self.ghost.position = (0.0, 0.0, _finite_or(latest.get("true_h", math.nan), z))
