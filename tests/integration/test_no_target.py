"""``companion run`` against a mock with no target (``sitl-mock --no-target``): it must not arm,
must say why in one line, and exit non-zero (issue 14 item 4).  Real processes, real UDP."""

from __future__ import annotations

import json
from pathlib import Path

from sitl_mock.launch import start_mock
from tests.integration.test_companion_run import companion

ROOT = Path(__file__).resolve().parents[2]


def short_wait_config(tmp_path: Path) -> Path:
    text = (ROOT / "configs" / "mock_case2.toml").read_text(encoding="utf-8")
    assert "\ntarget_timeout_s = 10.0" in text
    cfg = tmp_path / "short_wait.toml"
    cfg.write_text(text.replace("\ntarget_timeout_s = 10.0", "\ntarget_timeout_s = 2.0"),
                   encoding="utf-8")
    return cfg


def test_no_target_no_arming_one_line_exit_1(tmp_path: Path) -> None:
    truth = tmp_path / "truth.jsonl"
    mock = start_mock("--speed", "1", "--no-target", "--truth", str(truth))
    try:
        proc = companion("run", "--target", f"udpin:127.0.0.1:{mock.onboard_remote}",
                         "--config", str(short_wait_config(tmp_path)), "--log", str(tmp_path),
                         "--json")
    finally:
        mock.stop()
    assert proc.returncode == 1, proc.stderr[-2000:]
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["reason"].startswith("no target reports (FOLLOW_TARGET (system 2)) within 2 s")
    assert s["landed"] is False and s["setpoints_sent"] == 0
    ended = [ln for ln in proc.stderr.splitlines() if ln.startswith("companion: ended:")]
    assert len(ended) == 1 and "not arming" in ended[0]
    states = [json.loads(ln) for ln in truth.read_text().splitlines()]
    assert not any(x.get("armed") for x in states if x.get("kind") == "state")
    assert {x.get("mode") for x in states if x.get("kind") == "state"} == {"HOLD"}  # never OFFBOARD


def test_builtin_reference_flies_without_a_target(tmp_path: Path) -> None:
    mock = start_mock("--speed", "1", "--no-target")
    try:
        proc = companion("run", "--target", f"udpin:127.0.0.1:{mock.onboard_remote}",
                         "--reference", "builtin", "--duration", "2", "--log", str(tmp_path),
                         "--json", "--quiet")
    finally:
        mock.stop()
    assert proc.returncode == 0, proc.stderr[-2000:]
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["landed"] is True and s["tracking_s"] >= 2.0 - 0.02
