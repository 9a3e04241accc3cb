"""SimResult's logged values and the batch API's errors."""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.protocol.downlink import format_arduino_float, format_value
from quadgs.simulator.batch import SimulationError, round_basic, round_full, simulate
from quadgs.simulator.firmware import FirmwareError


def _values(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    edges = [0.0, -0.0, 0.005, -0.005, 0.0049999, 0.015, 1.005, -2.675, 0.125, 1e-7]
    # Beyond what the firmware can print: nan on the line, rejected by the station.
    edges += [2.0**31, -(2.0**31) - 1, 214748.3647, 3e9, 5e9, 1e40, np.inf, -np.inf, np.nan]
    return np.concatenate([rng.normal(0, 3, 4000), rng.uniform(-1, 1, 2000) * 1e-3, edges])


def test_a_line_with_an_unprintable_field_is_not_logged(tmp_path):
    from quadgs.simulator.batch import _logged
    from quadgs.simulator.firmware import FLAG_BASIC, FLAG_FULL

    raw = np.tile(np.arange(21, dtype=float), (3, 1))
    raw[1, 4] = 1e12  # psi of a diverged estimator
    flags = np.array([FLAG_FULL, FLAG_FULL, FLAG_BASIC])
    logged = _logged(raw, flags)
    assert np.isfinite(logged["psi"][0]) and np.isnan(logged["t_ms"][1])
    assert np.isnan(logged["psi"][1]) and logged["z"][2] == 5.0


@pytest.mark.parametrize("decimals", [0, 2, 3, 4])
def test_full_line_rounding_equals_printing_then_parsing(decimals):
    x = _values(decimals)
    expected = np.array([float(format_value(v, decimals)) for v in x])
    assert np.isnan(expected).sum() >= 4
    np.testing.assert_array_equal(round_full(x, decimals), expected)


# protocol.downlink's float32 cast of 1e40 warns on its way to printing "inf".
@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")
def test_basic_line_rounding_equals_the_arduino_print_then_parsing():
    x = _values(9)
    texts = [format_arduino_float(v) for v in x]
    expected = np.array([np.nan if t in ("nan", "inf", "ovf") else float(t) for t in texts])
    assert np.isnan(expected).sum() >= 4
    np.testing.assert_array_equal(round_basic(x), expected)


def test_truth_needs_to_be_asked_for():
    result = simulate([], 1.0)
    with pytest.raises(SimulationError, match="truth=True"):
        result.truth  # noqa: B018


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"duration_s": 0}, SimulationError, "duration must be a positive number"),
        ({"duration_s": float("nan")}, SimulationError, "duration must be a positive number"),
        ({"profile": "medium"}, SimulationError, "unknown profile 'medium'"),
        ({"firmware": "v3"}, FirmwareError, "unknown firmware 'v3'"),
    ],
)
def test_bad_requests_are_refused_with_a_clear_message(kwargs, error, message):
    args = {"commands": [], "duration_s": 1.0, **kwargs}
    with pytest.raises(error, match=message):
        simulate(**args)


def test_nothing_is_sent_before_the_boot_ends():
    result = simulate([], 0.4)  # v2 boots for 0.5 s
    assert result.t_s.size == 0
    assert result.boot_s == pytest.approx(0.5)
