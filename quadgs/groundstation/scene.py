"""The dashboard's 3D view: the vehicle at its estimated attitude and height.

The scene is Z up (north, west, up); the spec's frames are NED/FRD, converted in one place,
:func:`euler_ned_to_viser_wxyz`. The default environment map and shadows are off: in software
WebGL they froze the page for seconds (``shared/notes/viser.md``).
"""

from __future__ import annotations

import math

import numpy as np

from quadgs.simulator.params import NOMINAL

#: Radius of the height reference's ring [m].
HREF_RING_M = 0.42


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
        The vehicle is simulated: draw a translucent ghost at its true attitude.
    """

    def __init__(self, scene, truth: bool) -> None:
        scene.configure_environment_map(hdri=None)
        scene.configure_default_lights(cast_shadow=False)
        scene.add_grid("/floor", width=4.0, height=4.0, cell_size=0.25, shadow_opacity=0.0)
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
