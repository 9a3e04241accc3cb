"""The importers on the shared hardware logs: counts, spans and the facts of
shared/reallogs/README.md come through (the logs are read in place, never copied)."""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest
from reallogs_support import needs_reallogs, reallog

from quadgs.cli import main
from quadgs.importers.bracket import read_bracket_tables
from quadgs.importers.detect import import_log, sniff
from quadgs.importers.export import write_table_csv
from quadgs.importers.phases import locate_phases

pytestmark = needs_reallogs

PX4 = "px4/esc_status_log.ulg"
APM = "ardupilot/robert_lefebvre_octo_PM.log"
ACSL = "acsl/log_20240621_103807.log.gz"
ACSL_STADIUM = "acsl/log_20240613_115633.log.gz"
ACSL_MOCAP = "acsl/mocap_log_20240621_103807.log.gz"


@pytest.fixture(scope="module")
def px4():
    return import_log(reallog(PX4))


@pytest.fixture(scope="module")
def apm():
    return import_log(reallog(APM))


@pytest.fixture(scope="module")
def acsl():
    return import_log(reallog(ACSL))


def test_formats_are_told_by_content(tmp_path):
    for name, kind in ((PX4, "px4-ulog"), (APM, "ardupilot-text"), (ACSL, "bracket-table")):
        copy = tmp_path / "no_extension"
        copy.write_bytes(reallog(name).read_bytes())
        assert sniff(copy) == kind


def test_px4_counts_and_scales(px4):
    assert px4.kind == "px4-ulog" and px4.motor_count == 4
    assert len(px4["motor_cmd"]) == 364  # actuator_outputs instance 1 (UAVCAN)
    assert len(px4["motor_rpm"]) == 127 and len(px4["battery_v"]) == 73
    assert len(px4["attitude_q"]) == 1099 and len(px4["height_range_m"]) == 361
    # The UAVCAN raw command 0..8191 maps to 0..1; the largest raw value of motor 4 is 6158.4.
    assert px4["motor_cmd"].values[:, 3].max() * 8191 == pytest.approx(6158.41, abs=0.01)
    assert "UAVCAN" in px4["motor_cmd"].source
    # Lands at about 42 s (t = 0 at the log's start).
    landed = px4["landed"]
    assert 42.0 < landed.t_s[np.argmax(landed.values)] < 43.5
    assert px4.span_s[1] == pytest.approx(43.97, abs=0.05)


def test_px4_hover_facts(px4):
    assert px4["collective_cmd"].between(11, 27).mean() == pytest.approx(0.343, abs=0.0005)
    assert px4["battery_v"].between(11, 27).mean() == pytest.approx(22.03, abs=0.005)
    assert px4["motor_rpm"].between(11, 27).mean() == pytest.approx(2358, rel=0.005)


def test_px4_escs_unequally_loaded_and_current_mis_scaled(px4):
    rpm, current, landed = px4["motor_rpm"], px4["motor_current_a"], px4["landed"]
    air = np.interp(rpm.t_s, landed.t_s, landed.values.astype(float)) < 0.5
    assert np.argsort(rpm.values[air].mean(axis=0)).tolist() == [0, 1, 2, 3]
    np.testing.assert_allclose(current.values[air].mean(axis=0), [5.2, 6.3, 6.6, 8.0], atol=0.25)
    assert any("mis-scaled" in w for w in px4.warnings)


def test_px4_gzip_is_the_same(px4, tmp_path):
    packed = tmp_path / "log.ulg.gz"
    packed.write_bytes(gzip.compress(reallog(PX4).read_bytes()))
    again = import_log(packed)
    assert again.series.keys() == px4.series.keys()
    np.testing.assert_array_equal(again["motor_rpm"].values, px4["motor_rpm"].values)


def test_ardupilot_text_counts_and_time(apm):
    assert apm.kind == "ardupilot-text"
    assert apm.motor_count == 8 and "X" in apm.vehicle.frame
    assert len(apm["collective_cmd"]) == 1443 and len(apm["attitude_rad"]) == 1362
    assert len(apm["position_ned_m"]) == 777 and len(apm["battery_v"]) == 68
    # GPS time of week from 594438201 to 594593600 ms: the rebuilt clock keeps that span.
    gps_t = apm["position_ned_m"].t_s
    assert gps_t[-1] - gps_t[0] == pytest.approx(155.399, abs=1e-6)
    # The clock also holds between the performance monitor's messages: one every NLoop
    # main loops at 100 Hz, here timed by the GPS.
    from quadgs.importers.dataflash_text import read_messages_text

    pm = read_messages_text(reallog(APM)).types["PM"]
    inside = (pm.t_s > pm.t_s[0] + 12) & (pm.t_s < pm.t_s[-1])
    np.testing.assert_allclose(
        np.diff(pm.t_s)[inside[1:]], pm.values["NLoop"][1:][inside[1:]] / 100.0, atol=0.3
    )
    # 12 s of the log (the take-off among them) come before the first GPS fix.
    assert apm.span_s[1] - apm.span_s[0] == pytest.approx(167.1, abs=0.2)
    assert apm.mode_names == ("ALT_HOLD", "LOITER", "STABILIZE")
    assert apm["battery_v"].values[0] == pytest.approx(14.99)  # 1499 cV
    assert any("rebuilt" in w for w in apm.warnings)


def test_ardupilot_hover_throttle(apm):
    thr = apm["collective_cmd"].values * 1000.0
    msgs = [e.text for e in apm.events]
    assert "EV 16 take-off" in msgs
    from quadgs.importers.dataflash_text import read_messages_text

    ctun = read_messages_text(reallog(APM)).types["CTUN"]
    climb_cmps, alt_m = ctun.values["CRate"], ctun.values["BarAlt"]
    steady = (np.abs(climb_cmps) < 50) & (alt_m > 1.0) & (thr > 0)
    assert thr[steady].mean() == pytest.approx(277, abs=5)
    assert thr[steady].std() == pytest.approx(29, abs=4)
    volts = np.interp(ctun.t_s[steady] - ctun.t_s[0], apm["battery_v"].t_s, apm["battery_v"].values)
    assert volts.min() >= 13.4 and volts.max() <= 14.4


def test_acsl_generic_tables():
    tables = read_bracket_tables(reallog(ACSL))
    flight = tables["LogDataTag"]
    assert len(flight.names) == 102 and flight.values.shape == (3318, 102)
    assert flight.unit("U control input U1") == "N"
    t = flight.column("Current time")
    assert 1.0 / np.median(np.diff(t)) == pytest.approx(100.0, rel=1e-3)
    mocap = read_bracket_tables(reallog(ACSL_MOCAP))["MocapTag"]
    assert len(mocap.names) == 15
    assert np.median(np.diff(mocap.column("Mocap time"))) == pytest.approx(0.0027, abs=5e-5)


def test_acsl_hover_facts(acsl):
    assert acsl.motor_count == 8 and acsl.vehicle.frame == "X8COPTER"
    assert acsl.vehicle.mass_kg == 1.92
    assert acsl.vehicle.inertia_kgm2[0, 0] == pytest.approx(2.27199e-2)
    t0 = 0.068092  # the log's first "Current time"; README times are in the log's clock
    u1 = acsl["thrust_cmd_n"].between(12.7 - t0, 26.5 - t0)
    assert np.median(u1) == pytest.approx(23.09, abs=0.01)
    assert acsl["motor_cmd"].between(12.7 - t0, 26.5 - t0).mean() == pytest.approx(0.398, abs=1e-3)
    assert "height_mocap_m" in acsl and len(acsl["height_mocap_m"]) == 11441
    assert "battery_v" in acsl.lacks and "motor_rpm" in acsl.lacks


def test_flight_phases_located(px4, acsl, apm):
    ph = locate_phases(apm)
    assert ph.height_source == "height_baro_m"  # the GPS fix comes after the take-off
    take_off_event = next(e.t_s for e in apm.events if e.text == "EV 16 take-off")
    assert take_off_event < ph.takeoff_s < take_off_event + 6.0
    assert 160.0 < ph.landing_s < 166.0
    ph = locate_phases(acsl)
    assert ph.height_source == "height_mocap_m"
    assert 10.0 < ph.takeoff_s < 11.0 and 28.0 < ph.landing_s < 29.5
    assert any(a < 22 and b > 26 for a, b in ph.hovers)
    ph = locate_phases(px4)
    assert ph.takeoff_s is None  # it starts in the air
    assert 40.0 < ph.landing_s < 43.0
    assert any(a < 12 and b > 24 for a, b in ph.levels)
    stadium = import_log(reallog(ACSL_STADIUM))
    hover = next(w for w in locate_phases(stadium).hovers if w[1] - w[0] > 5)
    u1 = stadium["thrust_cmd_n"].between(*hover)
    assert u1.mean() == pytest.approx(26.30, abs=0.1)


def test_analyze_and_import_cli(tmp_path, capsys):
    out = tmp_path / "a.json"
    assert main(["analyze", str(reallog(PX4)), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Nominal model identified from this flight" in text and "Lacks:" in text
    # The data start 4 s into the log's clock, on which the landing "at 41.0 s" is said.
    assert "px4-ulog log, 40.0 s (t = 4.0-44.0 s), t = 0 at ULog timestamp" in text
    data = json.loads(out.read_text())
    assert data["format"] == "quadrec-analysis/1" and data["findings"] == []
    phases = data["diagnostics"]["import"]["phases"]
    assert phases["takeoff_s"] is None and 40.0 < phases["landing_s"] < 43.0
    assert data["diagnostics"]["import"]["channels"]["motor_rpm"]["samples"] == 127
    # What it lacks is in the import's diagnostics (and the summary's Lacks line), once.
    assert "motor_thrust_cmd_n" in data["diagnostics"]["import"]["lacks"]
    assert not any("lacks" in w for w in data["warnings"])
    csv_path = tmp_path / "t.csv"
    assert main(["import", str(reallog(PX4)), "--out", str(csv_path)]) == 0
    lines = csv_path.read_text().splitlines()
    header = next(line for line in lines if not line.startswith("#")).split(",")
    assert header[:2] == ["t_s", "motor_cmd.1"] and "motor_rpm.4" in header


def test_csv_round_trip(px4, tmp_path):
    path = tmp_path / "px4.csv"
    write_table_csv(px4, path)
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    header = lines[start].split(",")
    k = header.index("battery_v")
    rows = [line.split(",") for line in lines[start + 1 :]]
    got = np.array([[float(r[0]), float(r[k])] for r in rows if r[k] != ""])
    np.testing.assert_allclose(got[:, 0], px4["battery_v"].t_s, atol=1e-6)
    np.testing.assert_allclose(got[:, 1], px4["battery_v"].values, rtol=1e-8)


def test_a_verdict_beside_unexplained_windows_says_what_was_ruled_out():
    from quadgs.analyzer import analyze

    # The stadium flight differs from its identified model in a few manoeuvre windows that
    # no effect and no flight condition explains: "nothing missing" alone would contradict them.
    from quadgs.groundstation.analyze_panel import Snapshot, verdict_markdown

    result = analyze(reallog(ACSL_STADIUM))
    summary = result.summary()
    assert "Where the recording and the identified model differ: " in summary
    verdict = next(line for line in summary.splitlines() if line.startswith("Verdict:"))
    assert "no effect it tests explains the windows above" in verdict, summary
    assert "depends on none of the flight's conditions" in verdict
    page = verdict_markdown(Snapshot(state="done", recording=ACSL_STADIUM, result=result.to_json()))
    assert "differ, but no effect it tests explains them" in page, page
