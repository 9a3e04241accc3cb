"""quadrec/1 recordings: written, read back, and what the reader tolerates or refuses."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadgs.protocol.downlink import FULL_FIELDS
from quadgs.protocol.errors import RecordingError
from quadgs.protocol.recording import RecordingWriter, read_recording


def write(tmp_path, text: str, name: str = "flight.csv"):
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8"))
    return path


def test_written_file_reads_back_exactly(tmp_path):
    path = tmp_path / "flight.csv"
    rows = [[20 * i, 1, 0.01 * i, -0.02, 0.5, 0.123456789] for i in range(5)]
    columns = ("t_ms", "armed", "phi", "theta", "z", "true_h")
    with RecordingWriter(path, {"source": "sim", "firmware": "v2"}, columns) as writer:
        for row in rows:
            writer.write_row(row)
        writer.write_row(dict(zip(columns, [100, 0, 1.5, 2.5, 3.5, math.nan], strict=True)))
    text = path.read_text()
    assert text.startswith("# format: quadrec/1\n# source: sim\n# firmware: v2\nt_ms,armed,")
    rec = read_recording(path)
    assert rec.meta == {"format": "quadrec/1", "source": "sim", "firmware": "v2"}
    assert rec.columns == columns and len(rec) == 6 and rec.warnings == []
    np.testing.assert_array_equal(rec.data["phi"][:5], [0.01 * i for i in range(5)])
    assert math.isnan(rec.data["true_h"][5])
    assert rec.analysis_columns() == columns[:-1]
    assert not rec.has_full_profile() and "psi" in rec.missing_columns()


@given(
    st.lists(
        st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=3, max_size=3),
        max_size=20,
    )
)
def test_float_values_survive_exactly(tmp_path_factory, rows):
    path = tmp_path_factory.mktemp("rec") / "r.csv"
    with RecordingWriter(path, {}, ("a", "b", "c")) as writer:
        for row in rows:
            writer.write_row(row)
    rec = read_recording(path)
    assert rec.data["a"].tolist() == [r[0] for r in rows]
    assert rec.data["c"].tolist() == [r[2] for r in rows]


def test_full_profile_recording(tmp_path):
    path = tmp_path / "full.csv"
    with RecordingWriter(path, {"profile": "full"}, FULL_FIELDS) as writer:
        writer.write_row([0.0] * 21)
    rec = read_recording(path)
    assert rec.has_full_profile() and rec.missing_columns() == ()


def test_basic_profile_with_receive_time(tmp_path):
    rec = read_recording(write(tmp_path, "# format: quadrec/1\nrx_s,z,w\n0.0,0.5,0.0\n"))
    assert rec.has_basic_profile() and not rec.has_full_profile()


def test_flushes_within_a_second_so_a_crash_loses_at_most_a_second(tmp_path):
    path = tmp_path / "live.csv"
    writer = RecordingWriter(path, {}, ("t_ms", "z"), flush_interval_s=0.2)
    header_bytes = path.stat().st_size
    assert header_bytes > 0  # the header is on disk at creation
    writer.write_row([0, 0.5])
    assert path.stat().st_size == header_bytes  # buffered
    time.sleep(0.25)
    writer.write_row([20, 0.5])
    assert read_recording(path, strict=True).data["t_ms"].tolist() == [0, 20]
    writer.write_row([40, 0.5])
    writer.flush_if_due(time.monotonic() + 0.3)
    assert len(read_recording(path)) == 3
    writer.close()
    writer.close()


def test_lenient_on_what_is_not_ambiguous(tmp_path):
    text = (
        "\ufeff# format: quadrec/1\r\n# vehicle : sim \r\n\r\n"
        ' "t_ms" , z ,w, extra\r\n'
        "0, 0.5 ,0.0,7\r\n"
        "# a note\r\n"
        "20,0.51,-0.01,8\r\n\r\n\r\n"
    )
    rec = read_recording(write(tmp_path, text))
    assert rec.columns == ("t_ms", "z", "w", "extra")
    assert rec.meta["vehicle"] == "sim"
    assert rec.data["z"].tolist() == [0.5, 0.51]
    assert len(rec.warnings) == 1 and "line 6" in rec.warnings[0]


def test_a_crash_mid_write_drops_the_last_line_with_a_warning(tmp_path):
    rec = read_recording(write(tmp_path, "# format: quadrec/1\nt_ms,z,w\n0,0.5,0\n20,0.5"))
    assert len(rec) == 1
    assert rec.warnings == [
        "%s line 4: last line has 2 of 3 cells (cut short by a crash?): dropped"
        % (tmp_path / "flight.csv")
    ]
    rec = read_recording(write(tmp_path, "# format: quadrec/1\nt_ms,z,w\n0,0.5,0\n20,0.5,0.0-"))
    assert len(rec) == 1 and "cut short: dropped" in rec.warnings[0]
    rec = read_recording(write(tmp_path, "# format: quadrec/1\nt_ms,z,w\n0,0.5,0\n20,0.5,0.01"))
    assert len(rec) == 2 and "no line end: kept" in rec.warnings[0]


def test_no_format_line_is_refused_unless_lenient(tmp_path):
    path = write(tmp_path, "t_ms,z,w\n0,0.5,0\n")
    with pytest.raises(RecordingError, match="line 1: no '# format: quadrec/1' line"):
        read_recording(path)
    rec = read_recording(path, strict=False)
    assert len(rec) == 1 and "no '# format: quadrec/1' line" in rec.warnings[0]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "# format: quadrec/1\nt_ms,z,pwm3\n0,0.5,1200\n20,0.5,abc\n40,0.5,1200\n",
            "flight.csv line 4: column 'pwm3': 'abc' is not a number",
        ),
        ("# format: quadrec/1\nt_ms,z\n0,\n20,0.5\n", "flight.csv line 3: column 'z': empty cell"),
        (
            "# format: quadrec/1\nt_ms,z\n0\n20,0.5\n",
            "flight.csv line 3: 1 cells, the header has 2",
        ),
        ("# format: quadrec/1\nt_ms,z\n0,1,2\n", "flight.csv line 3: 3 cells, the header has 2"),
        ("# format: quadrec/2\nt_ms,z\n", "flight.csv: format 'quadrec/2' is not supported"),
        ("# format: quadrec/1\n\n", "flight.csv: no header row"),
        ("# format: quadrec/1\nt_ms,,z\n", "flight.csv line 2: header column 2 has no name"),
        ("# format: quadrec/1\nz,z\n", "flight.csv line 2: column 'z' appears twice"),
        ("# format: quadrec/1\n0,0.5\n", "flight.csv line 2: header column 1 is the number '0'"),
    ],
)
def test_error_messages_name_file_line_and_column(tmp_path, text, message):
    with pytest.raises(RecordingError) as caught:
        read_recording(write(tmp_path, text))
    assert message in str(caught.value)
    assert isinstance(caught.value, ValueError)


def test_unreadable_files(tmp_path):
    with pytest.raises(RecordingError, match="no such file"):
        read_recording(tmp_path / "missing.csv")
    with pytest.raises(RecordingError, match="is a directory"):
        read_recording(tmp_path)
    path = tmp_path / "bin.csv"
    path.write_bytes(b"# format: quadrec/1\nt_ms\n\xff\xfe\n")
    with pytest.raises(RecordingError, match=r"bin\.csv line 3: not UTF-8"):
        read_recording(path)


def test_writer_refuses_what_it_cannot_write(tmp_path):
    for columns, message in [
        ((), "at least one column"),
        (("a", "a"), "repeat"),
        (("a,b",), "cannot be written"),
    ]:
        with pytest.raises(RecordingError, match=message):
            RecordingWriter(tmp_path / "x.csv", {}, columns)
    with pytest.raises(RecordingError, match="does not fit"):
        RecordingWriter(tmp_path / "x.csv", {"a": "two\nlines"}, ("t",))
    with RecordingWriter(tmp_path / "y.csv", {}, ("a", "b")) as writer:
        with pytest.raises(RecordingError, match="1 values for 2 columns"):
            writer.write_row([1])
        with pytest.raises(RecordingError, match="missing \\['b'\\]"):
            writer.write_row({"a": 1})


@given(st.text(alphabet='#:, \r\n0123456789.-abcz_"', max_size=200))
def test_any_text_reads_or_fails_with_a_recording_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "f.csv"
    path.write_text("# format: quadrec/1\n" + text, encoding="utf-8")
    try:
        rec = read_recording(path)
    except RecordingError as error:
        assert str(path) in str(error)
    else:
        assert all(len(v) == len(rec) for v in rec.data.values())
