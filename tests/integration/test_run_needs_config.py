"""``companion run`` without ``--config`` flies only the built-in mock (issue 14 item 8): the
default config is the mock's vehicle.  Real processes and bytes: the mock as it is (flown, see
tests/integration/test_companion_run.py) and the mock behind a forwarder that rewrites its
AUTOPILOT_VERSION's uid, as another autopilot would answer (refused, one line, nothing armed)."""

from __future__ import annotations

import json
import socket
import threading
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.launch import start_mock
from tests.integration.test_companion_run import companion

OTHER_UID = 0x0123456789ABCDEF


class UidRewriter:
    """Sits where the mock sends its onboard traffic; forwards both ways, re-encoding any
    AUTOPILOT_VERSION from the mock with ``uid`` = OTHER_UID."""

    def __init__(self, listen_port: int, companion_port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", listen_port))
        self.sock.settimeout(0.2)
        self.companion = ("127.0.0.1", companion_port)
        self.mock: tuple[str, int] | None = None
        self.rewritten = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        rx = mavlink.MAVLink(None)
        tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        while not self.stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            if addr == self.companion:
                if self.mock is not None:
                    self.sock.sendto(data, self.mock)
                continue
            self.mock = addr
            try:
                msgs = rx.parse_buffer(data) or []
            except mavlink.MAVError:
                msgs = []
            if any(m.get_type() == "AUTOPILOT_VERSION" for m in msgs):
                out = b""
                for m in msgs:
                    if m.get_type() == "AUTOPILOT_VERSION":
                        m.uid = OTHER_UID
                        out += m.pack(tx)
                        self.rewritten += 1
                    else:
                        out += m.get_msgbuf()
                data = out
            self.sock.sendto(data, self.companion)

    def __enter__(self) -> UidRewriter:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.sock.close()


def test_without_config_another_autopilot_is_refused_in_one_line(tmp_path: Path) -> None:
    from sitl_mock.launch import free_udp_ports

    truth = tmp_path / "truth.jsonl"
    mock = start_mock("--speed", "1", "--truth", str(truth))
    companion_port = free_udp_ports(1)[0]
    try:
        with UidRewriter(mock.onboard_remote, companion_port) as fwd:
            proc = companion("run", "--target", f"udpin:127.0.0.1:{companion_port}",
                             "--log", str(tmp_path), "--quiet")
    finally:
        mock.stop()
    assert fwd.rewritten >= 1
    assert proc.returncode == 1, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("companion run: error: no --config"), lines
    assert f"{OTHER_UID:#x}" in lines[0]
    states = [json.loads(ln) for ln in truth.read_text().splitlines()]
    assert not any(x.get("armed") for x in states if x.get("kind") == "state")


def test_with_a_config_that_autopilot_is_flown(tmp_path: Path) -> None:
    from sitl_mock.launch import free_udp_ports

    cfg = Path(__file__).resolve().parents[2] / "configs" / "mock_case2.toml"
    mock = start_mock("--speed", "1", "--target-rate", "20")
    companion_port = free_udp_ports(1)[0]
    try:
        with UidRewriter(mock.onboard_remote, companion_port):
            proc = companion("run", "--target", f"udpin:127.0.0.1:{companion_port}",
                             "--config", str(cfg), "--duration", "2", "--log", str(tmp_path),
                             "--json", "--quiet")
    finally:
        mock.stop()
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1])["landed"] is True
