"""The multi-effect evaluation's scoring of a compass offset read against the set-down heading."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def evaluation():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "eval_analyzer.py"
    spec = importlib.util.spec_from_file_location("eval_analyzer", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _row(start_deg, effects, offset_deg, se_deg, ties):
    finding = {
        "effect": "compass_bias",
        "parameters": {"deg": offset_deg},
        "uncertainty": {"deg": se_deg},
        "indistinguishable_from": ["compass_soft_iron"],
    }
    return {
        "heading_deg": start_deg,
        "effects": effects,
        "verdict": ["compass_bias"],
        "findings": [finding],
        "ties": ties,
    }


def test_a_start_read_as_a_compass_offset_names_the_tie_only_at_the_start(evaluation):
    # Standard-set flight 28: set down at 7 deg, no compass effect, a compass offset of
    # 7.18 +- 0.17 deg named beside its stated tie with the set-down heading.
    tie = [evaluation.SET_DOWN_TIE]
    right = evaluation.score_multi(_row(7.0, [], 7.18, 0.17, tie))
    assert right["wrong"] == [] and right["full"]
    # Not the start's value, or the tie not stated: a wrong name.
    assert evaluation.score_multi(_row(7.0, [], 10.5, 0.17, tie))["wrong"] == ["compass_bias"]
    assert evaluation.score_multi(_row(7.0, [], 7.18, 0.17, []))["wrong"] == ["compass_bias"]
    # Within 3 standard errors of a poorly read offset.
    assert evaluation.score_multi(_row(7.0, [], 11.0, 1.5, tie))["wrong"] == []


def test_a_compass_offset_hidden_by_the_start_is_named_only_at_their_sum(evaluation):
    # Flight 29's draw: set down at -14 deg with an offset of -9.28 deg: the offset read
    # against north is their sum.
    tie = [evaluation.SET_DOWN_TIE]
    effects = ["compass_bias:deg=-9.279"]
    named = evaluation.score_multi(_row(-14.0, effects, -23.0, 0.3, tie))["named"]
    assert named["compass_bias"]
    named = evaluation.score_multi(_row(-14.0, effects, -14.0, 0.3, tie))["named"]
    assert not named["compass_bias"]
