"""What the firmware-in-the-loop tests need from Debian, as pytest marks."""

import shutil
from pathlib import Path

import pytest

#: Marks for a test that builds the sketch and runs it in simavr: skipped, with the package
#: to install, where the toolchain or the emulator's headers are missing.
NEEDS_AVR_EMULATOR = [
    pytest.mark.avr,
    pytest.mark.skipif(
        shutil.which("avr-gcc") is None, reason="avr-gcc not installed (Debian: gcc-avr)"
    ),
    pytest.mark.skipif(
        not Path("/usr/include/simavr/sim_avr.h").exists(),
        reason="simavr headers not installed (Debian: libsimavr-dev)",
    ),
]
