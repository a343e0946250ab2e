"""`companion run` over a serial line and over TCP: real processes, a real pseudo-terminal pair
(``sitl-mock --serial pty`` keeps the master end, the companion opens /dev/pts/N with pyserial)
and a real TCP connection (``sitl-mock --tcp 0``); and the link options refusing, in one line,
what a command cannot use.  Behaviour only: landed, disarmed, rc 0; never timing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_mock.launch import start_mock

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.integration


def companion(*args: str, timeout_s: float = 180.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "companion", *args], capture_output=True,
                          text=True, timeout=timeout_s, env=env, cwd=str(ROOT), check=False)


def fly(mock_flags: tuple[str, ...], url_of: object, tmp_path: Path,
        duration_s: str) -> tuple[subprocess.CompletedProcess[str], dict, dict]:
    mock = start_mock("--speed", "1", "--seed", "3", *mock_flags)  # 1: robust on a busy host
    try:
        assert callable(url_of)
        proc = companion("run", "--target", url_of(mock.ready), "--duration", duration_s,
                         "--log", str(tmp_path), "--json")
    finally:
        _, err = mock.stop()
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc, json.loads(proc.stdout.strip().splitlines()[-1]), mock.counters(err)


def test_run_flies_the_mock_over_a_serial_pty_and_lands(tmp_path: Path) -> None:
    proc, s, mock = fly(("--serial", "pty"),
                        lambda ready: f"serial://{ready['onboard_serial']}:921600", tmp_path, "3")
    assert s["reason"] == "landed and disarmed" and s["landed"] is True
    assert s["offboard_failsafes"] == 0 and s["tracking_s"] >= 3.0 - 0.02
    assert s["link"].startswith("serial:///dev/pts/") and s["link"].endswith(":921600")
    assert s["rx_bytes"] > 10_000 and s["setpoints_transmitted"] > 20
    # everything the mock heard came over the pty: as many good frames as packets, no UDP
    assert mock["ok"] > 20 and mock["gcs_datagrams"] == 0
    assert mock["bad_crc"] == 0 and mock["garbage"] == 0 and mock["truncated"] == 0
    assert s["link_counters"].get("bad_crc", 0) == 0


def test_run_flies_the_mock_over_tcp_and_lands(tmp_path: Path) -> None:
    _, s, mock = fly(("--tcp", "0"), lambda ready: "tcp://%s:%d" % tuple(ready["onboard_tcp"]),
                     tmp_path, "1")
    assert s["reason"] == "landed and disarmed" and s["landed"] is True
    assert s["link"].startswith("tcp://127.0.0.1:") and s["stream_garbage_bytes"] == 0
    assert mock["ok"] > 20 and mock["garbage"] == 0


@pytest.mark.parametrize(("argv", "message"), [
    (["run", "--target", "udp://:0", "--reference-link", "udpout://127.0.0.1:9"],
     "--reference-link 'udpout://127.0.0.1:9' is refused: the reference link only receives"),
    (["run", "--target", "serial:///dev/ttyACM0"], "no baud rate"),
    (["run", "--target", "http://127.0.0.1:80"], "unknown scheme"),
    (["identify", "--target", "udpin://:99999"], "outside 0..65535"),
    (["replay", "flights/none.tlog", "--to", "udp://:14550"], "replay sends and never listens"),
])
def test_a_form_a_command_cannot_use_is_one_line_rc_2(argv: list[str], message: str) -> None:
    proc = companion(*argv, timeout_s=60)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and message in proc.stderr


@pytest.mark.parametrize(("url", "message"), [
    ("serial:///dev/no-such-port:57600", "No such file or directory (is the device plugged in?"),
    ("serial:///dev/null:57600", "cannot open serial:///dev/null:57600"),  # not a serial port
    ("tcp://127.0.0.1:{closed}", "Connection refused (is mavlink-router"),
])
def test_a_link_that_cannot_be_opened_is_one_line(url: str, message: str, tmp_path: Path) -> None:
    import socket

    with socket.socket() as s:  # a TCP port nobody serves
        s.bind(("127.0.0.1", 0))
        closed = s.getsockname()[1]
    proc = companion("run", "--target", url.format(closed=closed), "--log", str(tmp_path),
                     timeout_s=60)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and message in proc.stderr


def test_a_serial_link_that_goes_away_in_flight_ends_the_run_with_one_line(tmp_path: Path) -> None:
    """The mock dies in flight (the cable is pulled): the pty hangs up, the companion says which
    link closed and why, in one line, rc 1 -- no traceback, no waiting forever."""
    mock = start_mock("--speed", "1", "--serial", "pty")
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    url = f"serial://{mock.ready['onboard_serial']}:921600"
    proc = subprocess.Popen([sys.executable, "-m", "companion", "run", "--target", url,
                             "--duration", "60", "--log", str(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=str(ROOT))
    try:
        assert proc.stderr is not None
        for line in proc.stderr:
            if "armed; taking off" in line:
                mock.proc.kill()
                break
        rest = proc.stderr.read()
        assert proc.wait(timeout=60) == 1
    finally:
        if proc.poll() is None:
            proc.kill()
        mock.stop()
    errors = [line for line in rest.splitlines() if "error" in line]
    assert len(errors) == 1 and "Traceback" not in rest
    assert f"link {url} closed" in errors[0]
    assert "Input/output error" in errors[0] or "end of file" in errors[0]  # how a pty hangs up
