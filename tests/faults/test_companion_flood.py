"""100 000 mutated datagrams at the UDP port of a real ``companion run`` while it flies a mock.

The datagrams (tests/faults/mutations.py, :func:`companion_seeds`: telemetry and target reports,
cut, bit-flipped, MAVLink 1, unknown ids, NaN / inf / 1e9 m / zero quaternions / time going
back, from unexpected system ids, glued together) are sent from a stranger's socket to the port
the companion listens on, paced by the companion's own socket backlog (``/proc/net/udp``) so the
kernel drops none.  Checked, from the companion's JSON summary, its tlog and sidecar:

* it keeps running, flies on, lands on Ctrl-C, exits 0 with 0 failsafes;
* every datagram is read (none dropped) and counted by kind exactly as the same codec and
  session count the same bytes offline;
* FOLLOW_TARGET from a system other than flight.target_sysid (2) is counted and never reaches
  the flight core (every target report in the sidecar is from system 2);
* every SET_ATTITUDE_TARGET in the tlog has finite values.

Frames the flood would carry from the autopilot's (1) or target's (2) system ids are left out:
without signing nothing tells a forged autopilot from the real one (that is what signing is for,
see test_companion_signing.py), and the target's FOLLOW_TARGET is *meant* to move the reference.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from companion.app import session_config
from companion.config import load_config
from companion.link.codec import MavlinkCodec
from companion.link.session import OffboardSession
from sitl_mock.launch import ROOT, start_mock

from .mutations import Mutator, companion_seeds

pytestmark = [pytest.mark.faults, pytest.mark.integration]

N_DATAGRAMS = 100_000
CHUNK = 50  # datagrams sent between two looks at the companion's socket backlog
MAX_BACKLOG_BYTES = 48_000  # of the ~208 kB receive buffer (skb overhead included)
CONFIG = ROOT / "configs" / "mock_case2.toml"


def _flood(seed: int) -> list[bytes]:
    """N_DATAGRAMS mutated datagrams with no valid frame from system 1 or 2."""
    probe = MavlinkCodec()
    out: list[bytes] = []
    for dg in Mutator(np.random.default_rng(seed), companion_seeds()).datagrams(
            N_DATAGRAMS + N_DATAGRAMS // 50):
        if any(f.sysid in (1, 2) for f in probe.decode(dg.data).frames):
            continue
        out.append(dg.data)
        if len(out) == N_DATAGRAMS:
            break
    assert len(out) == N_DATAGRAMS
    return out


def expected_counters(datagrams: list[bytes]) -> dict[str, int]:
    """What the companion's codec and session count on these bytes (offline, same code)."""
    session = OffboardSession(session_config(load_config(CONFIG)))
    for k, data in enumerate(datagrams):
        session.receive_datagram(data, k * 1e-4)
    return session.counters


def udp_socket_stats(port: int) -> tuple[int, int] | None:
    """(rx_queue bytes, drops) of the 127.0.0.1:port UDP socket, from /proc/net/udp."""
    want = f"0100007F:{port:04X}"
    try:
        lines = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return None
    for line in lines:
        cols = line.split()
        if cols[1] == want:
            return int(cols[4].split(":")[1], 16), int(cols[-1])
    return None


def _reader(stream: object, lines: list[str], flying: threading.Event) -> None:
    for line in stream:  # type: ignore[attr-defined]
        lines.append(line)
        if "armed; taking off" in line:
            flying.set()


def test_hundred_thousand_mutated_datagrams_at_the_companion_port_while_flying(
        tmp_path: Path) -> None:
    datagrams = _flood(seed=7)
    expected = expected_counters(datagrams)
    assert expected.get("foreign_follow_target", 0) > 0 and expected.get("non_finite", 0) > 0
    # vehicle time = wall time: the flood saturates the companion's core, and at --speed 2 each of
    # its stalls is twice as long for the vehicle (one CI run tripped the supervisor that way)
    mock = start_mock("--speed", "1", "--seed", "3", "--target-rate", "20")
    listen = mock.onboard_remote
    env = dict(os.environ, PYTHONPATH=str(ROOT), MAVLINK20="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "companion", "run", "--target", f"udpin:127.0.0.1:{listen}",
         "--duration", "300", "--log", str(tmp_path), "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=str(ROOT))
    lines: list[str] = []
    flying = threading.Event()
    reader = threading.Thread(target=_reader, args=(proc.stderr, lines, flying), daemon=True)
    reader.start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    drops = None
    try:
        assert flying.wait(60.0), "companion never took off:\n" + "".join(lines[-20:])
        sock.bind(("127.0.0.1", 0))
        for k in range(0, N_DATAGRAMS, CHUNK):
            while (st := udp_socket_stats(listen)) is not None and st[0] > MAX_BACKLOG_BYTES:
                assert proc.poll() is None, "companion died during the flood"
                time.sleep(0.002)
            for data in datagrams[k:k + CHUNK]:
                sock.sendto(data, ("127.0.0.1", listen))
        deadline = time.monotonic() + 20.0
        while (st := udp_socket_stats(listen)) is not None and st[0] > 0 \
                and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.2)  # the last datagrams leave the endpoint's queue
        st = udp_socket_stats(listen)
        drops = st[1] if st is not None else None
        assert proc.poll() is None, "companion died during the flood:\n" + "".join(lines[-20:])
        proc.send_signal(signal.SIGINT)  # land
        assert proc.stdout is not None  # stderr belongs to the reader thread
        timer = threading.Timer(90.0, proc.kill)
        timer.start()
        try:
            out = proc.stdout.read()
            proc.wait()
        finally:
            timer.cancel()
    finally:
        sock.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        mock.stop()
    reader.join(timeout=5)
    assert proc.returncode == 130, "".join(lines[-30:])  # interrupted (SIGINT), landed
    s = json.loads(out.strip().splitlines()[-1])
    assert s["landed"] is True and s["offboard_failsafes"] == 0, s["reason"]
    assert "Traceback" not in "".join(lines)

    # every datagram read and counted by kind
    if drops is not None:
        assert drops == 0, f"the kernel dropped {drops} datagrams (pacing failed)"
    assert s["rx_dropped"] == 0
    assert s["rx_datagrams"] >= N_DATAGRAMS
    got = s["link_counters"]
    for kind, n in expected.items():
        assert got.get(kind, 0) == n, (kind, got.get(kind, 0), n, got)

    # FOLLOW_TARGET of other systems: counted above, never fed to the core
    records = []
    for line in Path(s["sidecar"]).read_text().splitlines():
        records.append(json.loads(line))
    reports = [r for r in records if r.get("kind") == "flight_input"
               and r.get("type") == "TargetReport"]
    assert reports and {r["data"]["sysid"] for r in reports} == {2}

    # no non-finite setpoint ever sent
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(s["tlog"], dialect="common")
    n_tx = 0
    try:
        while (m := log.recv_match(type="SET_ATTITUDE_TARGET")) is not None:
            values = [*m.q, m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate, m.thrust]
            assert all(math.isfinite(v) for v in values), m
            if m.get_srcSystem() == 1 and m.get_srcComponent() == 191:
                n_tx += 1
    finally:
        log.close()
    assert n_tx == s["setpoints_transmitted"] > 0
