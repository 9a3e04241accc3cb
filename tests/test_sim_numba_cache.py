"""numba's cache directory follows the simulator's sources (see simulator/__init__.py)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import quadgs.simulator as simulator


def _cache_dir_of(package_parent: Path) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(package_parent)
    out = subprocess.run(
        [sys.executable, "-c", "import os, quadgs.simulator; print(os.environ['NUMBA_CACHE_DIR'])"],
        env=env,
        cwd=package_parent,
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    return out.stdout.strip()


def test_an_edit_to_a_called_kernel_starts_a_fresh_cache(tmp_path):
    (tmp_path / "quadgs").mkdir()
    (tmp_path / "quadgs" / "__init__.py").write_text("")
    copy = tmp_path / "quadgs" / "simulator"
    shutil.copytree(
        Path(simulator.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__")
    )
    before = _cache_dir_of(tmp_path)
    assert before == _cache_dir_of(tmp_path), "the key is a pure function of the sources"
    with (copy / "firmware.py").open("a") as source:
        source.write("\n# an edit\n")
    after = _cache_dir_of(tmp_path)
    assert before != after
    assert Path(after).parent == Path(before).parent


def test_a_cache_dir_chosen_by_the_user_is_kept(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "mine"))
    out = subprocess.run(
        [sys.executable, "-c", "import numba, quadgs.simulator; print(numba.config.CACHE_DIR)"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    assert out.stdout.strip() == str(tmp_path / "mine")
