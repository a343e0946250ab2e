"""The table ``companion demo`` / ``run`` print (issue 14 item 5): the true error first when the
truth is known, and every figure named by what it is measured against."""

from __future__ import annotations

import pytest

from companion.flight_table import print_flight as _print_flight

DEMO = {"reason": "landed and disarmed", "rmse_ep_m": 0.016, "max_ep_m": 0.04,
        "rmse_true_ep_m": 0.031, "max_true_ep_m": 0.07, "rmse_true_ref_m": 0.012,
        "rmse_true_follow_m": 0.027, "setpoints_sent": 900,
        "setpoints_per_s": 31.5, "landed": True, "tracking_s": 20.0}


def printed(summary: dict, capsys: pytest.CaptureFixture[str]) -> list[str]:
    _print_flight(summary, "t")
    return capsys.readouterr().out.splitlines()


def test_demo_table_shows_the_true_error_before_the_filtered_one(
        capsys: pytest.CaptureFixture[str]) -> None:
    lines = printed(DEMO, capsys)
    true_rms = [i for i, ln in enumerate(lines) if "0.031" in ln]
    own_rms = [i for i, ln in enumerate(lines) if "0.016" in ln]
    assert true_rms and own_rms and true_rms[0] < own_rms[0]
    assert "true target" in lines[true_rms[0]] and "rmse_true_ep_m" in lines[true_rms[0]]
    assert "filtered reference" in lines[own_rms[0]] and "rmse_ep_m" in lines[own_rms[0]]
    split = [i for i, ln in enumerate(lines) if "0.012" in ln or "0.027" in ln]
    assert len(split) == 2 and true_rms[0] < split[0] < own_rms[0]  # the split under the total
    assert "rmse_true_ref_m" in lines[split[0]] and "rmse_true_follow_m" in lines[split[1]]


def test_without_truth_no_none_row_and_the_own_error_is_still_named(
        capsys: pytest.CaptureFixture[str]) -> None:
    run = {k: v for k, v in DEMO.items() if "true" not in k}
    lines = printed(run | {"rmse_true_ep_m": None, "rmse_true_ref_m": None,
                           "rmse_true_follow_m": None}, capsys)
    assert not any("true target" in ln for ln in lines)
    assert any("filtered reference" in ln and "0.016" in ln for ln in lines)
    assert not any(ln.strip().endswith("None") for ln in lines if "│" in ln)
