"""10 000 random and mutated datagrams at each port of a ``sitl-mock`` process.

It must keep running, keep answering (PING), count what it got by kind, and never let garbage
redirect a link.  Datagrams go out in bursts with short pauses so the kernel's receive buffer
does not drop most of them (a drop would be the OS's, not the mock's, but then nothing is tested).
"""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.codec import Encoder
from sitl_mock.launch import start_mock

pytestmark = [pytest.mark.integration, pytest.mark.faults]
N_PER_PORT = 10_000


def _valid_frames(enc: Encoder) -> list[bytes]:
    nan = math.nan
    msgs = [
        mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3),
        mavlink.MAVLink_command_long_message(1, 1, 511, 0, 30, 1e5, nan, nan, nan, nan, nan),
        mavlink.MAVLink_command_long_message(1, 1, 176, 0, nan, nan, nan, nan, nan, nan, nan),
        mavlink.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),  # other system
        mavlink.MAVLink_command_long_message(1, 1, 31337, 0, 0, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 128, [1, 0, 0, 0], nan, 0, 0, 0.5),
        mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 0, [3, 3, 3, 3], 0, 0, 0, 0.5),
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0, nan, 0, -1, 0, 0, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", nan, 9),
        mavlink.MAVLink_ping_message(1, 2, 0, 0),
    ]
    mav1 = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    v1 = bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav1, force_mavlink1=True))
    return [enc.encode(m) for m in msgs] + [v1]


def _datagrams(rng: np.random.Generator, n: int) -> list[bytes]:
    enc = Encoder(255, 190)
    valid = _valid_frames(enc)
    out: list[bytes] = []
    for i in range(n):
        kind = i % 6
        if kind == 0:  # random bytes
            out.append(rng.bytes(int(rng.integers(1, 300))))
        elif kind == 1:  # bit flips in a valid frame
            b = bytearray(valid[int(rng.integers(len(valid)))])
            for _ in range(int(rng.integers(1, 4))):
                b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
            out.append(bytes(b))
        elif kind == 2:  # truncated valid frame
            b = valid[int(rng.integers(len(valid)))]
            out.append(b[: int(rng.integers(1, len(b)))])
        elif kind == 3:  # random magic-led headers (unknown ids, bad lengths, MAVLink 1 magic)
            magic = 0xFD if rng.random() < 0.7 else 0xFE
            out.append(bytes([magic]) + rng.bytes(int(rng.integers(5, 80))))
        elif kind == 4:  # valid frames with NaN / out-of-range fields, other targets
            out.append(valid[int(rng.integers(len(valid)))])
        else:  # several frames glued with garbage in between
            parts = [valid[int(rng.integers(len(valid)))], rng.bytes(7),
                     valid[int(rng.integers(len(valid)))]]
            out.append(b"".join(parts))
    return out


def test_ten_thousand_bad_datagrams_per_port_are_counted_and_survived() -> None:
    mock = start_mock("--no-target")
    rng = np.random.default_rng(12345)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.5)
    try:
        for port in (mock.onboard_port, mock.gcs_port):
            for k, data in enumerate(_datagrams(rng, N_PER_PORT)):
                sock.sendto(data, ("127.0.0.1", port))
                if k % 100 == 99:
                    time.sleep(0.004)
        time.sleep(0.5)
        assert mock.proc.poll() is None, "the mock died"
        # Still answering: a PING on the onboard link.
        enc = Encoder(255, 190)
        answered = False
        for attempt in range(20):
            sock.sendto(enc.encode(mavlink.MAVLink_ping_message(42, attempt, 0, 0)),
                        ("127.0.0.1", mock.onboard_port))
            deadline = time.monotonic() + 0.5
            while time.monotonic() < deadline and not answered:
                try:
                    data, _ = sock.recvfrom(4096)
                except TimeoutError:
                    break
                answered = b"\xfd" in data and data[7] == mavlink.MAVLINK_MSG_ID_PING \
                    and data[5] == 1
            if answered:
                break
        assert answered, "no PING reply after the fuzzing"
    finally:
        sock.close()
        _out, err = mock.stop()
    assert mock.proc.returncode == 0, err[-3000:]
    c = mock.counters(err)
    bad = c["bad_crc"] + c["mavlink1"] + c["unknown_id"] + c["truncated"] + c["garbage"] \
        + c["undecodable"]
    assert bad > 0.5 * 2 * N_PER_PORT, c  # most random/mutated datagrams counted as bad
    assert c["invalid"] > 0 and c["other_target"] > 0, c
    assert c["ok"] > 0 and c["mavlink1"] > 0, c
