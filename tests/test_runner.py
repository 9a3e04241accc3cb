"""The batch executor on a real local process pool and a real Dask cluster, and sweeps.

The Dask tests start a scheduler and two worker processes on 127.0.0.1 (dask.distributed's
LocalCluster with processes=True) and close them in teardown.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path

import pytest

from quadgs.cli import main
from quadgs.runner.executor import ClusterError, run_tasks
from quadgs.runner.flights import fly
from quadgs.runner.sweep import SweepError, read_sweep

TESTS = Path(__file__).resolve().parent
HOVER = TESTS.parent / "quadgs" / "simulator" / "examples" / "v2_hover.csv"


@pytest.fixture(scope="module")
def worker_path():
    """Workers are new processes: they find the test task module through PYTHONPATH."""
    saved_path, saved_env = list(sys.path), os.environ.get("PYTHONPATH")
    sys.path.insert(0, str(TESTS))
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(TESTS), saved_env]))
    try:
        yield importlib.import_module("runner_tasks")
    finally:
        sys.path[:] = saved_path
        if saved_env is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = saved_env


@pytest.fixture(scope="module")
def dask_cluster(worker_path):
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=50,
    )
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def test_the_local_pool_returns_every_result_once(worker_path):
    outcomes = list(run_tasks(worker_path.square, range(7), processes=2))
    assert sorted(o.index for o in outcomes) == list(range(7))
    assert {o.index: o.result for o in outcomes} == {i: i * i for i in range(7)}
    assert all(o.ok and o.attempts == 1 for o in outcomes)


@pytest.mark.parametrize("where", ["inline", "pool", "dask"])
def test_a_task_that_fails_once_is_retried_and_one_that_always_fails_is_reported(
    where, worker_path, tmp_path, request
):
    cluster = request.getfixturevalue("dask_cluster") if where == "dask" else None
    processes = 1 if where == "inline" else 2
    flaky = list(
        run_tasks(
            worker_path.fail_once, [str(tmp_path / "m")], cluster=cluster, processes=processes
        )
    )
    assert [(o.ok, o.attempts, o.result) for o in flaky] == [(True, 2, "second time lucky")]
    bad = list(run_tasks(worker_path.always_fail, [1, 2], cluster=cluster, processes=processes))
    assert sorted(o.index for o in bad) == [0, 1]
    for o in bad:
        assert not o.ok and o.attempts == 2 and o.result is None
        assert f"ValueError: task {o.task} always fails" in o.error


def test_no_scheduler_is_one_clear_error():
    pytest.importorskip("distributed")
    with pytest.raises(ClusterError, match=r"no Dask scheduler answers at tcp://127\.0\.0\.1:9"):
        list(run_tasks(abs, [1], cluster="tcp://127.0.0.1:9", connect_timeout_s=1.0))


def _write_sweep(tmp_path: Path, body: str) -> Path:
    (tmp_path / "hover.csv").write_text(HOVER.read_text())
    (tmp_path / "bad.csv").write_text("t,var,value\n1,1,oops\n")
    spec = tmp_path / "sweep.toml"
    spec.write_text(body)
    return spec


SWEEP = """
duration_s = 8
commands = ["hover.csv"]
seeds = [3]
[[grid]]
[[grid]]
mass = { delta_kg = [0.05, 0.1] }
"""


def test_a_sweep_on_a_dask_cluster_matches_single_flights(dask_cluster, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    spec = _write_sweep(tmp_path, SWEEP)
    out = tmp_path / "sweep.parquet"
    code = main(["simulate", "--sweep", str(spec), "--out", str(out), "--cluster", dask_cluster])
    assert code == 0
    rows = sorted(pq.read_table(out).to_pylist(), key=lambda r: r["flight"])
    assert [r["effects"] for r in rows] == ["", "mass:delta_kg=0.05,kg=0", "mass:delta_kg=0.1,kg=0"]
    assert [r["mass.delta_kg"] for r in rows][1:] == [0.05, 0.1]
    for row, flight in zip(rows, read_sweep(spec).flights, strict=True):
        alone = fly(flight)
        assert row["status"] == "ok"
        assert {k: row[k] for k in alone} == alone
    assert rows[0]["airborne_s"] > 3, "the hover script flies"


def test_a_sweep_with_a_failing_flight_reports_it_and_exits_3(tmp_path, capsys):
    pq = pytest.importorskip("pyarrow.parquet")
    spec = _write_sweep(tmp_path, SWEEP.replace("duration_s = 8", "duration_s = 3"))
    flights = tmp_path / "flights"
    (flights / "flight00001.csv").mkdir(parents=True)  # flight 1 cannot write its recording
    out = tmp_path / "sweep.parquet"
    args = ["--out", str(out), "--processes", "1", "--record-dir", str(flights)]
    assert main(["simulate", "--sweep", str(spec), *args]) == 3
    rows = sorted(pq.read_table(out).to_pylist(), key=lambda r: r["flight"])
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert rows[1]["attempts"] == 2 and "flight00001.csv" in rows[1]["error"]
    assert rows[1]["recording"] is None and rows[1]["ticks"] is None
    assert (flights / "flight00002.csv").is_file() and rows[2]["ticks"] > 100
    err = capsys.readouterr().err
    assert "3 flights (1 failed)" in err and "flight 1 failed after 2 attempts" in err


def test_random_draws_are_reproducible_and_in_range(tmp_path):
    spec = _write_sweep(
        tmp_path,
        """
duration_s = 5
commands = "hover.csv"
seeds = 2
[[random]]
draws = 6
seed = 4
motor_gain = { motor = [1, 4], scale = [0.9, 1.0] }
""",
    )
    first, again = read_sweep(spec), read_sweep(spec)
    assert first.flights == again.flights and len(first.flights) == 12
    drawn = {f.effects for f in first.flights}
    assert len(drawn) == 6
    for (effect,) in drawn:
        params = dict(p.split("=") for p in effect.split(":")[1].split(","))
        assert params["motor"] in {"1", "2", "3", "4"} and 0.9 <= float(params["scale"]) <= 1.0


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("duration_s = 5\ncommands = 'hover.csv'\nspeed = 2\n", "unknown key 'speed'"),
        ("commands = 'hover.csv'\n", "duration_s is missing"),
        ("duration_s = 5\ncommands = 'nope.csv'\n", "command script"),
        ("duration_s = 5\ncommands = 'bad.csv'\n", "bad.csv:2"),
        ("duration_s = 5\ncommands = 'hover.csv'\n[[grid]]\nwind = { v = [1] }\n", "wind"),
        ("duration_s = 5\ncommands = 'hover.csv'\n[[grid]]\nmass = { grams = [1] }\n", "grams"),
        (
            "duration_s = 5\ncommands = 'hover.csv'\n[[random]]\nmass = { delta_kg = [0, 1] }\n",
            "draws must be a count",
        ),
        ("duration_s = [", "not a TOML sweep file"),
    ],
)
def test_a_bad_sweep_file_is_one_line_naming_the_file(tmp_path, capsys, body, message):
    spec = _write_sweep(tmp_path, body)
    with pytest.raises(SweepError, match=message):
        read_sweep(spec)
    assert main(["simulate", "--sweep", str(spec), "--out", str(tmp_path / "o.parquet")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(spec) in err and message.split("'")[0] in err


def test_sweep_flights_are_picklable_tasks(tmp_path):
    import pickle

    task = read_sweep(_write_sweep(tmp_path, SWEEP)).flights[2]
    assert pickle.loads(pickle.dumps(task)) == task
