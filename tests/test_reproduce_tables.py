"""quadgs reproduce: the thesis's tables from the model, pinned, and the estimators' ranking."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadgs.reproduce import results as rs
from quadgs.reproduce import scenario as sc
from quadgs.reproduce import thesis_values as tv
from quadgs.simulator.design import design

ROOT = Path(__file__).resolve().parents[1]
KEYS = (
    "table_6_1",
    "table_8_1",
    "table_8_2",
    "table_9_1",
    "table_9_2",
    "observability",
    "discrete_lqr",
)


@pytest.fixture(scope="module")
def doc() -> dict:
    """The full 50 s chapter-9 run, seed 0 (about 4 s)."""
    return rs.to_json(rs.reproduce(seed=0))


@pytest.fixture(scope="module")
def doc_seed_1() -> dict:
    return rs.to_json(rs.reproduce(seed=1))


def test_every_table_has_project_beside_thesis(doc: dict) -> None:
    for key in KEYS:
        assert set(doc[key]) >= {"project", "thesis"}, key
    for key in ("table_9_1", "table_9_2"):
        for name, angles in doc[key]["thesis"].items():
            for angle in ("phi", "theta", "psi"):
                assert set(doc[key]["project"][name][angle]) == {"mse", "std", "mean"}
                assert set(angles[angle]) == {"mse", "std", "mean"}
    assert "ekf_bias" in doc["table_9_2"]["project"]
    json.dumps(doc)  # JSON-ready throughout


def test_table_6_1_within_half_a_percent(doc: dict) -> None:
    for p, t in zip(doc["table_6_1"]["project"], doc["table_6_1"]["thesis"], strict=True):
        for key in ("pwm0_us", "gain", "pwm_deq_us"):
            assert p[key] == pytest.approx(t[key], rel=0.005)


def test_table_8_1_three_fastest_poles_within_one_percent(doc: dict) -> None:
    dev = np.array(doc["table_8_1"]["deviation_pct"])
    assert np.all(dev[:3] < 1.0)
    assert np.all(np.array(doc["table_8_1"]["project"])[:, 0] < 0)


# Pinned project values (seedless: the closed loop is deterministic), +-0.03 s; and their
# distance to table 8.2: X, Y and psi within 8 %, Z's rise and settling 27 % and 39 % slow
# (the step times are read off figure 8.5's axes; see reproduce.scenario).
TABLE_8_2_PINNED = {
    "X": (3.58, 4.86),
    "Y": (3.58, 4.86),
    "Z": (2.00, 3.74),
    "psi": (2.24, 3.68),
}


@pytest.mark.parametrize("name", list(TABLE_8_2_PINNED))
def test_table_8_2_step_responses(doc: dict, name: str) -> None:
    project = doc["table_8_2"]["project"][name]
    rise, settling = TABLE_8_2_PINNED[name]
    assert project["rise_s"] == pytest.approx(rise, abs=0.03)
    assert project["settling_s"] == pytest.approx(settling, abs=0.03)
    thesis = tv.TABLE_8_2[name]
    tol = 0.45 if name == "Z" else 0.08
    assert project["rise_s"] == pytest.approx(thesis["rise_s"], rel=tol)
    assert project["settling_s"] == pytest.approx(thesis["settling_s"], rel=tol)


def test_table_8_1_height_poles_cannot_give_table_8_2_z() -> None:
    # The note in the JSON: a second-order step with table 8.1's height pair -1.06 +- 0.96j.
    sigma, omega = 1.06, 0.96
    t = np.linspace(0.0, 10.0, 10001)
    y = 1.0 - np.exp(-sigma * t) * (np.cos(omega * t) + sigma / omega * np.sin(omega * t))
    m = sc.step_metrics(t, y, sc.StepReference("Z", 0.0, 0.0, 1.0))
    assert m.rise_s == pytest.approx(1.93, abs=0.01)
    assert m.settling_s == pytest.approx(4.06, abs=0.01)
    assert m.rise_s > 1.2 * tv.TABLE_8_2["Z"]["rise_s"]


def test_step_metrics_definitions() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    y = 1.0 - np.exp(-t)  # first order, tau = 1 s
    m = sc.step_metrics(t, y, sc.StepReference("X", 0.0, 0.0, 1.0))
    assert m.rise_s == pytest.approx(np.log(10.0), abs=0.011)
    assert m.settling_s == pytest.approx(np.log(50.0), abs=0.011)


def test_observability_four_and_six_and_controllable(doc: dict) -> None:
    obs = doc["observability"]
    for kind in ("forces", "gravity"):
        assert obs["project"][kind] == obs["thesis"][kind]
    assert obs["project"]["forces"]["rank"] == 4 and obs["project"]["gravity"]["rank"] == 6
    assert obs["project"]["fully_controllable"] is True


def test_discrete_lqr_against_a4(doc: dict) -> None:
    dl = doc["discrete_lqr"]["project"]
    assert dl["inside_unit_circle"] and dl["max_pole_modulus"] < 1.0
    assert dl["lqrd_max_deviation_pct_above_1"] < 0.3
    assert 3.0 < dl["plain_dlqr_max_deviation_pct_above_1"] < 4.0


def test_discrete_response_decays_from_each_initial_condition() -> None:
    resp = rs.discrete_response(design())
    assert set(resp) == {"phi", "theta", "psi", "height"}
    for label, (_, y) in resp.items():
        final = 1.0 if label == "height" else 0.0
        assert abs(y[-1] - final) < 0.01 * abs(y[0] - final), label


def mse(doc: dict, name: str, angle: str) -> float:
    for key in ("table_9_1", "table_9_2"):
        if name in doc[key]["project"]:
            return doc[key]["project"][name][angle]["mse"]
    raise KeyError(name)


@pytest.mark.parametrize("which", ["doc", "doc_seed_1"])
def test_estimator_ranking_that_holds_for_every_seed(which: str, request) -> None:
    d = request.getfixturevalue(which)
    for angle in ("phi", "theta", "psi"):
        # table 9.1: bias compensation beats the plain passive filter
        assert mse(d, "passive_bias", angle) < mse(d, "passive_complementary", angle)
        # table 9.2: the linear filter is the worst Kalman filter
        assert mse(d, "linear_kalman", angle) > mse(d, "improved_kalman", angle)
        assert mse(d, "linear_kalman", angle) >= mse(d, "ekf", angle)
    # the 57-degree bound: the EKF's yaw is an order of magnitude better (thesis: 99 vs 1.07)
    assert mse(d, "ekf", "psi") < mse(d, "improved_kalman", "psi") / 10
    # first filter worst on yaw: the atan2 jumps of its gyro-integrated heading
    assert mse(d, "first_complementary", "psi") == max(
        mse(d, n, "psi") for n in ("first_complementary", "passive_complementary", "ekf")
    )


def test_estimator_ranking_and_magnitude_against_the_thesis_seed_0(doc: dict) -> None:
    ranking = doc["estimators"]["ranking"]
    assert ranking["psi"]["pairs_in_thesis_order"] == 14  # of 15
    assert ranking["phi"]["pairs_in_thesis_order"] >= 11
    assert ranking["theta"]["pairs_in_thesis_order"] >= 10
    oom = doc["estimators"]["order_of_magnitude"]
    outside = {(n, a) for n, d in oom.items() for a, v in d.items() if not v["within_10x"]}
    # every MSE within 10x of the thesis but the linear filter's theta (explained in the notes)
    assert outside == {("linear_kalman", "theta")}


def test_cli_reproduce_writes_json_and_figures(tmp_path: Path) -> None:
    out, rep = tmp_path / "r.json", tmp_path / "report"
    flags = ["--duration", "40", "--json", str(out), "--report", str(rep)]
    proc = subprocess.run(
        [sys.executable, "-m", "quadgs.cli", "reproduce", *flags],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    for title in ("Table 6.1", "Table 8.1", "Table 8.2", "Table 9.1", "Table 9.2"):
        assert title in proc.stdout
    data = json.loads(out.read_text())
    assert set(data) >= set(KEYS)
    for name in ("fig_8_5", "fig_9_3", "fig_9_4", "fig_9_8", "fig_10_5"):
        png = rep / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.stat().st_size > 10_000


def test_cli_reproduce_rejects_a_too_short_flight() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "quadgs.cli", "reproduce", "--duration", "20"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "--duration 20" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_cli_reproduce_report_onto_a_file_is_one_line(tmp_path: Path) -> None:
    target = tmp_path / "taken"
    target.write_text("not a directory")
    proc = subprocess.run(
        [sys.executable, "-m", "quadgs.cli", "reproduce", "--report", str(target)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert str(target) in proc.stderr and "Traceback" not in proc.stderr
    assert target.read_text() == "not a directory"
