"""MAVLink 2 signing in ``companion run --signing-key FILE [--require-signed-telemetry]``.

Against a real ``sitl-mock --signing-key`` process on 127.0.0.1:

* with the mock's key the flight completes (take-off, tracking, landing, 0 failsafes), every
  frame the companion sent is signed (and the mock accepted all of them), and the key appears in
  no output or log;
* with a wrong key the mock refuses every frame of the companion and the companion ends with a
  one-line error that names the cause (bad signatures), not a traceback;
* without a key the mock refuses the companion's commands: a clear failure before take-off;
* a key file readable by others is refused; ``--require-signed-telemetry`` against an unsigned
  autopilot ignores (and counts) its frames and says so.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_mock.launch import ROOT, start_mock

pytestmark = [pytest.mark.faults, pytest.mark.integration]

KEY = bytes.fromhex("5a" * 16 + "c3" * 16)
WRONG_KEY = bytes(range(32))
IFLAG_SIGNED = 0x01


def _key_file(tmp_path: Path, key: bytes, name: str = "signing.key", mode: int = 0o600) -> Path:
    path = tmp_path / name
    path.write_text(key.hex() + "\n")
    os.chmod(path, mode)
    return path


def _quick_config(tmp_path: Path, connect_timeout_s: float = 2.0) -> Path:
    text = (ROOT / "configs" / "mock_case2.toml").read_text()
    assert "connect_timeout_s = 10.0" in text
    cfg = tmp_path / "quick.toml"
    cfg.write_text(text.replace("connect_timeout_s = 10.0",
                                f"connect_timeout_s = {connect_timeout_s}"))
    return cfg


def companion(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MAVLINK20="1")
    return subprocess.run([sys.executable, "-m", "companion", *args], capture_output=True,
                          text=True, timeout=timeout_s, env=env, cwd=str(ROOT), check=False)


def _tlog_frames(path: Path) -> list[bytes]:
    """Raw frames of a tlog (8-byte timestamp + one MAVLink 2 frame per record)."""
    data = path.read_bytes()
    frames, i = [], 0
    while i + 8 + 12 <= len(data):
        j = i + 8
        n = 10 + data[j + 1] + 2 + (13 if data[j + 2] & IFLAG_SIGNED else 0)
        frames.append(data[j:j + n])
        i = j + n
    return frames


def test_signed_flight_completes_and_everything_sent_is_signed(tmp_path: Path) -> None:
    key_path = _key_file(tmp_path, KEY)
    mock = start_mock("--speed", "3", "--seed", "4", "--signing-key", str(key_path),
                      "--target-rate", "20")
    try:
        proc = companion("run", "--target", f"udpin:127.0.0.1:{mock.onboard_remote}",
                         "--duration", "3", "--log", str(tmp_path / "log"), "--json",
                         "--signing-key", str(key_path), "--require-signed-telemetry")
    finally:
        _out, err = mock.stop()
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["reason"] == "landed and disarmed" and s["landed"] is True
    assert s["offboard_failsafes"] == 0 and s["tracking_s"] >= 3.0 - 0.02
    assert s["signing"] is True and s["require_signed_telemetry"] is True
    assert not {"unsigned", "bad_signature"} & set(s["link_counters"]), s["link_counters"]
    c = mock.counters(err)
    assert c["unsigned"] == c["bad_signature"] == c["replayed"] == 0, c
    assert c["ok"] == c["onboard_datagrams"] > 0, c  # the mock accepted every datagram
    sent = [f for f in _tlog_frames(Path(s["tlog"])) if f[5] == 1 and f[6] == 191]
    assert len(sent) >= s["setpoints_transmitted"] > 0
    assert all(f[2] & IFLAG_SIGNED for f in sent)
    stamps = [int.from_bytes(f[-12:-6], "little") for f in sent]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)  # strictly increasing
    logs = proc.stdout + proc.stderr + Path(s["sidecar"]).read_text()
    assert KEY.hex() not in logs and KEY.hex()[:16] not in logs


@pytest.mark.parametrize("mode", ["udpin", "udpout"])
def test_wrong_key_is_refused_by_the_mock_and_reported_in_one_line(tmp_path: Path,
                                                                    mode: str) -> None:
    """udpin: the companion hears the mock (every frame a bad signature) and says so; it never
    adopts a peer, so it sends nothing.  udpout: it sends (heartbeats) to the mock's port and
    the mock refuses every frame; the mock never answers a refused sender."""
    mock = start_mock("--speed", "3", "--signing-key", str(_key_file(tmp_path, KEY)))
    url = (f"udpin:127.0.0.1:{mock.onboard_remote}" if mode == "udpin"
           else f"udpout:127.0.0.1:{mock.onboard_port}")
    try:
        proc = companion("run", "--target", url,
                         "--config", str(_quick_config(tmp_path)), "--duration", "3",
                         "--log", str(tmp_path / "log"), "--quiet",
                         "--signing-key", str(_key_file(tmp_path, WRONG_KEY, "wrong.key")),
                         timeout_s=60)
    finally:
        _out, err = mock.stop()
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "no autopilot heartbeat" in lines[0], lines[0]
    c = mock.counters(err)
    assert c["ok"] == 0, c  # nothing of the companion accepted
    if mode == "udpin":
        assert "bad signature" in lines[0] and "signing-key" in lines[0], lines[0]
    else:
        assert c["bad_signature"] > 0, c
    assert WRONG_KEY.hex() not in proc.stderr


def test_unsigned_companion_commands_are_refused_by_a_signing_mock(tmp_path: Path) -> None:
    mock = start_mock("--speed", "4", "--signing-key", str(_key_file(tmp_path, KEY)))
    try:
        # --config: without it the run would stop earlier, at the AUTOPILOT_VERSION the mock
        # never sends an unsigned asker (tests/integration/test_run_needs_config.py)
        proc = companion("run", "--target", f"udpin:127.0.0.1:{mock.onboard_remote}",
                         "--config", str(ROOT / "configs" / "mock_case2.toml"),
                         "--duration", "3", "--log", str(tmp_path / "log"), "--json", "--quiet")
    finally:
        _out, err = mock.stop()
    assert proc.returncode == 1, proc.stderr[-2000:]
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["landed"] is False and "offboard" in s["reason"].lower(), s["reason"]
    assert "unanswered" in s["reason"] or "failed" in s["reason"], s["reason"]
    c = mock.counters(err)
    assert c["ok"] == 0 and c["unsigned"] > 0, c


def test_key_file_readable_by_others_is_refused_with_one_line(tmp_path: Path) -> None:
    path = _key_file(tmp_path, KEY, mode=0o644)
    proc = companion("run", "--target", "udpin:127.0.0.1:0", "--signing-key", str(path),
                     "--log", str(tmp_path), timeout_s=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "accessible by others" in lines[0] and "chmod 600" in lines[0]
    assert KEY.hex() not in proc.stderr


def test_require_signed_without_key_is_a_usage_error(tmp_path: Path) -> None:
    proc = companion("run", "--target", "udpin:127.0.0.1:0", "--require-signed-telemetry",
                     "--log", str(tmp_path), timeout_s=60)
    assert proc.returncode == 2 and "needs --signing-key" in proc.stderr


def test_unsigned_telemetry_is_ignored_and_counted_when_signed_telemetry_is_required(
        tmp_path: Path) -> None:
    mock = start_mock("--speed", "3")  # no signing
    try:
        proc = companion("run", "--target", f"udpin:127.0.0.1:{mock.onboard_remote}",
                         "--config", str(_quick_config(tmp_path)), "--duration", "3",
                         "--log", str(tmp_path / "log"), "--quiet",
                         "--signing-key", str(_key_file(tmp_path, KEY)),
                         "--require-signed-telemetry", timeout_s=60)
    finally:
        mock.stop()
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "unsigned frames ignored" in lines[0], proc.stderr
