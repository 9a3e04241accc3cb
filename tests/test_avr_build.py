"""The v2 sketch builds with Debian's AVR toolchain for both Megas and fits them.

Builds from scratch into a temporary directory (so a stale tree cannot pass), then reads the
ELF's sections with avr-size and checks the Makefile's report against them.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parent.parent / "firmware"
#: Flash left with the bootloader (boards.txt upload.maximum_size) and SRAM, per MCU.
LIMITS = {"atmega1280": (126976, 8192), "atmega2560": (253952, 8192)}
#: Static RAM the sketch may use: the rest is stack (the EKF and the formatter nest a few
#: hundred bytes deep) and the Wire/Serial rings already counted here.
RAM_BUDGET_FRACTION = 0.5

pytestmark = [
    pytest.mark.avr,
    pytest.mark.skipif(
        shutil.which("avr-gcc") is None or shutil.which("avr-size") is None,
        reason="avr-gcc/avr-size not installed (Debian: gcc-avr avr-libc binutils-avr)",
    ),
    pytest.mark.skipif(
        not Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h").exists(),
        reason="Debian's arduino-core-avr is not installed",
    ),
]


def _sections(elf: Path) -> dict[str, int]:
    out = subprocess.run(["avr-size", "-A", str(elf)], capture_output=True, text=True, check=True)
    sizes = {}
    for line in out.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


@pytest.mark.parametrize("mcu", sorted(LIMITS))
def test_sketch_builds_and_fits(mcu: str, tmp_path: Path) -> None:
    build = tmp_path / mcu
    done = subprocess.run(
        ["make", "-C", str(FIRMWARE), "-j2", f"MCU={mcu}", f"BUILD={build}"],
        capture_output=True,
        text=True,
        check=False,
        timeout=170,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    elf, hexfile = build / "quadgs_v2.elf", build / "quadgs_v2.hex"
    assert elf.is_file() and hexfile.is_file()
    assert hexfile.read_text().startswith(":")
    # The ELF targets the requested core: avr51 is the 128 KiB family (ATmega1280), avr6
    # the 256 KiB one (ATmega2560).
    arch = subprocess.run(
        ["avr-objdump", "-f", str(elf)], capture_output=True, text=True, check=True
    ).stdout
    assert ("avr:51" in arch) == (mcu == "atmega1280"), arch
    assert ("avr:6" in arch) == (mcu == "atmega2560"), arch

    sizes = _sections(elf)
    flash = sizes[".text"] + sizes.get(".data", 0)
    ram = sizes.get(".data", 0) + sizes.get(".bss", 0)
    flash_limit, ram_limit = LIMITS[mcu]
    assert 0 < flash < flash_limit
    assert 0 < ram < RAM_BUDGET_FRACTION * ram_limit

    report = re.search(rf"{mcu} flash: (\d+) of (\d+) bytes", done.stdout)
    ram_report = re.search(rf"{mcu} ram: +(\d+) of (\d+) bytes", done.stdout)
    assert report and ram_report, done.stdout[-1000:]
    assert (int(report[1]), int(report[2])) == (flash, flash_limit)
    assert (int(ram_report[1]), int(ram_report[2])) == (ram, ram_limit)


def test_unknown_mcu_is_refused() -> None:
    done = subprocess.run(
        ["make", "-C", str(FIRMWARE), "MCU=atmega328p", "-n"], capture_output=True, text=True
    )
    assert done.returncode != 0
    assert "MCU must be atmega1280 or atmega2560" in done.stderr
