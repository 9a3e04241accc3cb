"""The page's pure parts: the attitude converter, the state and link text, plot thinning."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadgs.groundstation.control import Sticks, kill_capability
from quadgs.groundstation.plots import (
    LINK_RX_COLUMN,
    LINK_TX_COLUMN,
    LIVE_PLOTS,
    MAX_POINTS,
    OVERLAY_PHI_COLUMN,
    OVERLAY_PLOT,
    OVERLAY_THETA_COLUMN,
    fill_gaps,
    thin,
)
from quadgs.groundstation.readouts import link_html, readout_html, recordings_html, status_html
from quadgs.groundstation.recorder import RecordingInfo
from quadgs.groundstation.scene import (
    GRID_CELL_M,
    GRID_HALF_M,
    TRAIL_POINTS,
    euler_ned_to_viser_wxyz,
    floor_segments,
    trail_points,
)
from quadgs.groundstation.station import RING_COLUMNS, TRUTH_COLUMNS, StationStatus
from quadgs.protocol.downlink import FULL_FIELDS


@pytest.mark.parametrize(
    "angles", [(0.0, 0.0, 0.0), (0.2, 0.0, 0.0), (0.0, -0.3, 0.0), (0.1, 0.2, 2.5), (-0.4, 0.3, -1)]
)
def test_attitude_converter_matches_the_ned_frd_rotation_seen_from_z_up(angles):
    phi, theta, psi = angles
    R_ned = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
    T = np.diag([1.0, -1.0, -1.0])  # NED -> north-west-up and FRD -> forward-left-up
    wxyz = euler_ned_to_viser_wxyz(phi, theta, psi)
    R_scene = Rotation.from_quat([*wxyz[1:], wxyz[0]]).as_matrix()
    np.testing.assert_allclose(R_scene, T @ R_ned @ T, atol=1e-12)
    assert np.linalg.norm(wxyz) == pytest.approx(1.0)


def test_a_positive_roll_lowers_the_right_arm_in_the_scene():
    # FRD: positive roll is right wing down. The right arm is -y in the drawn (FLU) frame.
    R = Rotation.from_quat(np.roll(euler_ned_to_viser_wxyz(0.3, 0.0, 0.0), -1)).as_matrix()
    right_arm_tip = R @ np.array([0.0, -1.0, 0.0])
    assert right_arm_tip[2] < -0.2
    # Positive pitch is nose up.
    R = Rotation.from_quat(np.roll(euler_ned_to_viser_wxyz(0.0, 0.3, 0.0), -1)).as_matrix()
    assert (R @ np.array([1.0, 0.0, 0.0]))[2] > 0.2


def status(**changes) -> StationStatus:
    base = dict(
        firmware="v2",
        link_state="UP",
        armed=False,
        failsafe=False,
        landing_cut=False,
        kill_latched=False,
        kill_pending=False,
        kill_confirmed=False,
        streaming=True,
        sticks=Sticks(),
        profile="full",
        last_line_age_s=0.012,
        rx_Bps=7250.0,
        tx_Bps=240.0,
        baud=115200,
        baud_use=0.63,
        lines=1234,
        rejected={"checksum": 3, "field_count": 0},
    )
    base.update(changes)
    return StationStatus(**base)


def test_state_at_a_glance_names_every_flag():
    text = status_html(
        status(armed=True, failsafe=True, landing_cut=True, kill_latched=True, kill_pending=True),
        pilot=False,
        holder="mavlink:255",
    )
    for word in ("link up", "ARMED", "FAILSAFE", "landing cut", "KILL latched", "firmware v2"):
        assert word in text
    assert "watching: MAVLink ground station 255 flies" in text and "re-sending" in text
    quiet = status_html(status(link_state="DOWN", armed=None), pilot=True, holder=1)
    assert "link down" in quiet and "armed ?" in quiet and "you fly" in quiet
    assert "FAILSAFE" not in quiet
    assert "nobody flies" in status_html(status(), pilot=False, holder=None)


def test_link_health_shows_rates_use_age_and_rejects_by_reason():
    text = link_html(status())
    for piece in ("7250 B/s", "240 B/s", "63% of 115200 baud", "0.01 s ago", "checksum 3"):
        assert piece in text
    assert "field_count" not in text
    assert "no serial limit" in link_html(status(baud=None, baud_use=None))


def test_readout_carries_the_rows_wall_clock_receive_time():
    latest = {"z": 0.48, "z_ref": 0.5, "w": -0.1, "phi": 0.01, "theta": 0.0, "rx_s": 10.0}
    text = readout_html(latest | {f"pwm{i}": 1250.0 for i in range(1, 5)} | {"armed": 1.0}, 1e9)
    assert 'data-rx="1000000010.0000"' in text
    assert ">0.48<" in text and "climb +0.10" in text
    assert "data-rx" not in readout_html(latest, None)
    assert "no telemetry yet" in readout_html({"z": math.nan}, 0.0)


def test_thinning_bounds_the_points_and_keeps_the_newest():
    for n in (10, MAX_POINTS, MAX_POINTS + 1, 3001, 6000):
        idx = np.arange(n)[thin(n)]
        assert len(idx) <= MAX_POINTS and idx[-1] == n - 1


def test_gaps_are_held_for_the_plot():
    np.testing.assert_array_equal(
        fill_gaps(np.array([np.nan, 1.0, np.nan, np.nan, 3.0])), [0.0, 1.0, 1.0, 1.0, 3.0]
    )


def test_kill_says_what_it_can_do_on_each_firmware():
    assert "VAR 4 = 0" in kill_capability("v2")
    thesis = kill_capability("thesis")
    assert "h_ref = 0" in thesis and "motors keep running" in thesis


def test_recordings_list_shows_lengths_the_active_file_and_problems():
    from pathlib import Path

    items = [
        RecordingInfo(Path("/r/flight-2.csv"), 12.34, 617, True),
        RecordingInfo(Path("/r/flight-1.csv"), 60.0, 3001, False),
        RecordingInfo(Path("/r/bad.csv"), math.nan, 0, False, "bad.csv line 3: not a number"),
    ]
    text = recordings_html(items)
    assert "flight-2.csv (recording)" in text and "12.3 s" in text and "60.0 s" in text
    assert "bad.csv line 3: not a number" in text
    assert "No recordings yet" in recordings_html([])


def test_every_plotted_column_is_one_the_page_has():
    """A series naming a column nobody provides would draw nothing, silently."""
    provided = {*RING_COLUMNS, LINK_RX_COLUMN, LINK_TX_COLUMN}
    replayed = {*FULL_FIELDS, *TRUTH_COLUMNS, OVERLAY_PHI_COLUMN, OVERLAY_THETA_COLUMN}
    for spec in LIVE_PLOTS:
        missing = {s.column for s in spec.series} - provided
        assert not missing, (spec.title, missing)
        # A series that needs the simulator's truth is drawn only when there is truth.
        assert all(s.truth_only == (s.column in TRUTH_COLUMNS) for s in spec.series)
    assert {s.column for s in OVERLAY_PLOT.series} <= replayed


def test_the_trail_is_the_last_span_of_the_path_at_a_fixed_length_in_the_scene_frame():
    # 20 s flying north-east at 0.1 m/s each way, 1 m up, at an uneven telemetry rate with a
    # gap (NaN) in the middle.
    t = np.cumsum(np.r_[0.0, np.full(199, 0.07), np.full(200, 0.03)])
    north, east = 0.1 * t, 0.1 * t
    east[150:160] = np.nan
    points = trail_points(t, north, east, np.ones_like(t), span_s=10.0)
    assert points.shape == (TRAIL_POINTS, 3)
    # Oldest first, ending at the newest sample; the scene is north, west, up.
    np.testing.assert_allclose(points[-1], [0.1 * t[-1], -0.1 * t[-1], 1.0])
    np.testing.assert_allclose(points[0], [0.1 * (t[-1] - 10), -0.1 * (t[-1] - 10), 1.0])
    assert np.all(np.diff(points[:, 0]) > 0) and np.all(np.diff(points[:, 1]) < 0)
    # A short flight is drawn whole, still at the same length.
    short = trail_points(t[:5], north[:5], east[:5], np.ones(5), span_s=10.0)
    assert short.shape == (TRAIL_POINTS, 3) and short[0, 0] == 0.0
    # No truth (a real vehicle): nothing to draw.
    nan = np.full_like(t, np.nan)
    assert trail_points(t, nan, nan, nan) is None


def test_readout_gives_the_true_position_only_when_there_is_truth():
    row = {"z": 0.5, "z_ref": 0.5, "true_x": 1.234, "true_y": -0.5}
    assert "N +1.23 E -0.50</span> m" in readout_html(row, None)
    assert "position" not in readout_html({"z": 0.5}, None)


def test_the_floor_grid_is_lines_every_cell_both_ways_in_the_floor_plane():
    segments = floor_segments()
    lines = round(2 * GRID_HALF_M / GRID_CELL_M) + 1
    assert segments.shape == (2 * lines, 2, 3)
    assert np.all(segments[..., 2] == 0.0)
    # Each line spans the grid; the first family runs along y at every x tick, the other
    # along x at every y tick.
    along_y, along_x = segments[:lines], segments[lines:]
    np.testing.assert_allclose(along_y[:, :, 1], [[-GRID_HALF_M, GRID_HALF_M]] * lines)
    np.testing.assert_allclose(np.diff(along_y[:, 0, 0]), GRID_CELL_M)
    np.testing.assert_allclose(along_x[:, :, 0], [[-GRID_HALF_M, GRID_HALF_M]] * lines)
    np.testing.assert_allclose(np.diff(along_x[:, 0, 1]), GRID_CELL_M)
