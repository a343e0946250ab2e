"""companion.flightlog.reference_split: a flight's true error split into the reference's own
error against the true target and the true vehicle's error against that reference."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from companion.flightlog.reference_split import NONE, truth_metrics


def _target(t: float) -> list[float]:
    return [math.sin(t), math.cos(t), -(2.0 + 0.5 * math.sin(t))]


def _write(tmp_path: Path, ref_off: tuple[float, float, float],
           veh_off: tuple[float, float, float], offset: tuple[float, float, float],
           cut: bool = False) -> tuple[Path, Path]:
    """Steps every 10 ms from t = 10 s: the reference = target + offset + ref_off, the vehicle
    = that reference + veh_off; before t = 12 s (inside settle) both are 1 m further off."""
    side, truth = tmp_path / "f.jsonl", tmp_path / "f.truth.jsonl"
    lines, states = [], [json.dumps({"kind": "header"})]
    for k in range(1000, 2001):
        t = k / 100.0
        bad = 1.0 if t < 12.0 else 0.0
        g = _target(t)
        ref = [g[i] + offset[i] + ref_off[i] + bad for i in range(3)]
        veh = [ref[i] + veh_off[i] + bad for i in range(3)]
        lines.append(json.dumps({"k": "step", "t": 1000.0 + t, "kind": "step", "signals": {
            "t_s": t, "phase": "track", "p_target_ned_m": ref}}, separators=(",", ":")))
        states.append(json.dumps({"kind": "state", "t_s": t, "p_ned_m": veh, "target_p_ned_m": g}))
    lines.insert(5, json.dumps({"k": "event", "kind": "flight_input", "type": "TargetReport"}))
    side.write_text("\n".join(lines) + ("\n{\"k\":\"step\",\"phase\":\"track\",\"sig" if cut else "\n"),
                    encoding="utf-8")
    truth.write_text("\n".join(states) + "\n", encoding="utf-8")
    return side, truth


def test_the_split_recovers_both_errors_after_settle(tmp_path: Path) -> None:
    offset = (0.0, 0.0, -0.5)
    side, truth = _write(tmp_path, (0.03, 0.0, 0.0), (0.0, 0.04, 0.0), offset)
    s = truth_metrics(side, truth, settle_s=2.0, offset_ned_m=offset)
    assert s["rmse_true_ref_m"] == pytest.approx(0.03, abs=1e-6)
    assert s["rmse_true_follow_m"] == pytest.approx(0.04, abs=1e-6)
    assert s["rmse_true_ep_m"] == pytest.approx(0.05, abs=1e-6)  # the two offsets at right angles
    assert s["max_true_ep_m"] == pytest.approx(0.05, abs=1e-6)


def test_without_settle_the_first_seconds_count(tmp_path: Path) -> None:
    side, truth = _write(tmp_path, (0.03, 0.0, 0.0), (0.0, 0.04, 0.0), (0.0, 0.0, 0.0))
    s = truth_metrics(side, truth, settle_s=0.0, offset_ned_m=(0.0, 0.0, 0.0))
    assert s["rmse_true_ref_m"] > 0.5 and s["rmse_true_follow_m"] > 0.5


def test_a_cut_last_line_is_skipped_and_no_tracking_gives_none(tmp_path: Path) -> None:
    side, truth = _write(tmp_path, (0.0, 0.02, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), cut=True)
    s = truth_metrics(side, truth, settle_s=2.0, offset_ned_m=(0.0, 0.0, 0.0))
    assert s["rmse_true_ref_m"] == pytest.approx(0.02, abs=1e-6)
    assert s["rmse_true_follow_m"] == pytest.approx(0.0, abs=1e-9)
    empty = tmp_path / "empty.jsonl"
    empty.write_text('{"k":"note","kind":"note"}\n', encoding="utf-8")
    for side_log in (empty, tmp_path / "missing.jsonl"):
        got = truth_metrics(side_log, truth, 2.0, (0.0, 0.0, 0.0))
        assert {k: got[k] for k in NONE} == {
            "rmse_true_ref_m": None, "rmse_true_follow_m": None}
        assert got["rmse_true_ep_m"] is None
