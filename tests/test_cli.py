"""The quadgs dispatcher: every form of CLI.md exists, bad words get one line and exit 2."""

import importlib
import subprocess
import sys

import pytest

from quadgs.cli import DASHBOARD, SUBCOMMANDS, main


def _quadgs(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "quadgs.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_help_lists_every_form_of_the_spec():
    out = _quadgs("--help")
    assert out.returncode == 0
    for name in ("vehicle", "bridge", "simulate", "analyze", "design", "reproduce"):
        assert f"  {name} " in out.stdout


def test_unknown_command_is_one_clear_line_and_exit_2():
    out = _quadgs("frobnicate")
    assert out.returncode == 2
    assert "unknown command 'frobnicate'" in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize("form", [DASHBOARD, *SUBCOMMANDS.values()], ids=lambda f: f.module)
def test_every_form_has_its_module(form):
    module = importlib.import_module(form.module)
    assert callable(module.add_arguments)
    assert callable(module.run)


@pytest.mark.parametrize("name", sorted(SUBCOMMANDS))
def test_every_subcommand_answers_help(name, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([name, "--help"])
    assert exit_info.value.code == 0
    assert f"quadgs {name}" in capsys.readouterr().out
