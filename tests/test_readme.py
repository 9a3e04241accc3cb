"""Every code block in the README runs as written in a fresh shell, with no venv activated.

The two set-up commands are the exception that proves the rule by other means: the test-suite
command is what CI runs verbatim (so it must be the last line of ``.ci/run``, and running it
here would recurse), and the dashboard command's install step is the same ``pip install -e``
as the test command's, while its run step, ``.venv/bin/quadgs``, is started here for real.
Every other block runs in a scratch folder that sees the clone's ``.venv`` and ``quadgs/``, so
the files it writes do not land in the work tree.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SETUP_PREFIX = "python3.11 -m venv .venv && .venv/bin/pip install -e "


def _blocks() -> list[str]:
    text = (REPO / "README.md").read_text()
    return [b.strip() for b in re.findall(r"^```[a-z]*\n(.*?)^```", text, re.M | re.S)]


def _fresh_env() -> dict[str, str]:
    """The environment of a new shell: no venv on PATH, no VIRTUAL_ENV."""
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    bin_dir = str(REPO / ".venv" / "bin")
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p != bin_dir)
    return env


def _setup_blocks() -> list[str]:
    return [b for b in _blocks() if b.startswith(SETUP_PREFIX)]


def test_the_readme_has_exactly_two_setup_commands_and_ci_runs_the_second():
    setups = _setup_blocks()
    assert len(setups) == 2, f"set-up blocks: {setups}"
    dashboard, suite = setups
    assert "pytest" in suite and "pytest" not in dashboard
    ci_lines = (REPO / ".ci" / "run").read_text().strip().splitlines()
    assert ci_lines[-1] == suite, "CI must run the README's test command verbatim"
    assert dashboard.split("&&")[0] == suite.split("&&")[0], "both make the venv the same way"


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def test_the_dashboard_command_serves_the_page():
    dashboard = _setup_blocks()[0]
    run_step = dashboard.split("&&")[-1].strip()
    assert run_step == ".venv/bin/quadgs"
    if not (_port_free(8080) and _port_free(7447)):
        pytest.skip("port 8080 or 7447 is taken on this machine: the README's defaults")
    proc = subprocess.Popen(
        ["bash", "-c", run_step],
        cwd=REPO,
        env=_fresh_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 90
        seen = ""
        while "http://127.0.0.1:8080" not in seen:
            assert time.monotonic() < deadline, f"no URL printed: {seen!r}"
            line = proc.stdout.readline()
            assert line or proc.poll() is None, f"quadgs exited: {seen!r}"
            seen += line
        with urllib.request.urlopen("http://127.0.0.1:8080", timeout=10) as page:
            assert page.status == 200
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _other_blocks() -> list[str]:
    return [b for b in _blocks() if not b.startswith(SETUP_PREFIX)]


@pytest.mark.parametrize("block", _other_blocks(), ids=lambda b: b.split()[0:3].__str__())
def test_a_readme_block_runs_in_a_fresh_shell(block: str, tmp_path: Path):
    for name in (".venv", "quadgs"):
        (tmp_path / name).symlink_to(REPO / name)
    done = subprocess.run(
        ["bash", "-e", "-c", block],
        cwd=tmp_path,
        env=_fresh_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, f"exit {done.returncode}:\n{done.stdout[-2000:]}\n{done.stderr}"
