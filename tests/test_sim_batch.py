"""SimResult's logged values and the batch API's errors."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.downlink import format_arduino_float, format_value
from simulator.batch import SimulationError, round_basic, round_full, simulate
from simulator.firmware import FirmwareError


def _values(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    edges = np.array([0.0, -0.0, 0.005, -0.005, 0.0049999, 0.015, 1.005, -2.675, 0.125, 1e-7])
    return np.concatenate([rng.normal(0, 3, 4000), rng.uniform(-1, 1, 2000) * 1e-3, edges])


@pytest.mark.parametrize("decimals", [0, 2, 3, 4])
def test_full_line_rounding_equals_printing_then_parsing(decimals):
    x = _values(decimals)
    expected = np.array([float(format_value(v, decimals)) for v in x])
    np.testing.assert_array_equal(round_full(x, decimals), expected)


def test_basic_line_rounding_equals_the_arduino_print_then_parsing():
    x = _values(9)
    expected = np.array([float(format_arduino_float(v)) for v in x])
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
