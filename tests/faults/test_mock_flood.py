"""100 000 mutated and random datagrams at each UDP port of a running ``sitl-mock``.

The flood (``tests/faults/mutations.py``: random bytes, truncated and oversized frames, bad CRC,
MAVLink 1, unknown ids, valid frames with NaN/inf/1e9 m/zero quaternions, other system ids) goes
out in batches, each followed by a PING round trip on the same link: when the PING is answered
the mock has handled the whole batch, so the kernel's receive buffer never overflows and every
datagram reaches the mock.  Then:

* the mock is still running and answering;
* it received every datagram, and its counters by kind equal, exactly, what the sans-I/O codec
  says about the same bytes (nothing lost, nothing counted twice);
* it applied nothing: still disarmed, on the ground, in HOLD, and every number in its telemetry
  and in its ground-truth file is finite;
* it logged the bad input, at most once per link and kind per second.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sitl_mock.codec import Counters, Decoder
from sitl_mock.launch import start_mock
from sitl_mock.server import BAD_INPUT_LOG_PERIOD_S

from .mavclient import MAIN_AUTO, SUB_LOITER, Client, custom_mode
from .mutations import Mutator

pytestmark = [pytest.mark.faults, pytest.mark.integration]

N_PER_PORT = 100_000
BATCH = 150  # well inside the default 208 kB receive buffer (the mock asks for 1 MB)
CODEC_KINDS = ("ok", "bad_crc", "mavlink1", "unknown_id", "truncated", "garbage", "undecodable")
NUMERIC_TELEMETRY = ("LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION",
                     "GLOBAL_POSITION_INT", "HIGHRES_IMU")


def _finite(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, (list, tuple)):
        return all(_finite(v) for v in value)
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    return True


def _check_telemetry(msgs: list[Any]) -> int:
    n = 0
    for m in msgs:
        if m.get_type() in NUMERIC_TELEMETRY and m.get_srcSystem() == 1:
            assert _finite(m.to_dict()), m
            n += 1
    return n


def _flood_port(client: Client, seed: int) -> tuple[Counters, int, int]:
    """Send the flood through ``client``; return (expected codec counters, pings, telemetry)."""
    mut = Mutator(np.random.default_rng(seed))
    expected = Decoder()
    pings = telemetry = 0
    batch: list[bytes] = []
    for k, dg in enumerate(mut.datagrams(N_PER_PORT)):
        expected.decode_datagram(dg.data)
        batch.append(dg.data)
        if len(batch) == BATCH or k == N_PER_PORT - 1:
            for data in batch:
                client.send_raw(data)
            batch.clear()
            for _attempt in range(5):
                pings += 1
                if client.ping(timeout_s=2.0):
                    break
            else:
                raise AssertionError("the mock stopped answering PING")
            telemetry += _check_telemetry(client.inbox)
            client.inbox.clear()
    return expected.counters, pings, telemetry


def test_hundred_thousand_bad_datagrams_per_port_are_all_counted_and_none_applied(
        tmp_path: Path) -> None:
    truth = tmp_path / "truth.jsonl"
    mock = start_mock("--no-target", "--truth", str(truth))
    t0 = time.monotonic()
    expected = Counters()
    pings = 0
    try:
        for port, seed in ((mock.onboard_port, 101), (mock.gcs_port, 202)):
            with Client(("127.0.0.1", port)) as client:
                counters, n_ping, n_tel = _flood_port(client, seed)
                expected.add(counters)
                pings += n_ping
                assert n_tel > 0, "no telemetry came back during the flood"
                assert mock.proc.poll() is None, "the mock died"
                hb = client.wait_for(lambda m: m.get_type() == "HEARTBEAT"
                                     and m.get_srcSystem() == 1, 3.0)
                assert hb is not None
                assert hb.custom_mode == custom_mode(MAIN_AUTO, SUB_LOITER)
                assert not hb.base_mode & 128  # MAV_MODE_FLAG_SAFETY_ARMED
    finally:
        _out, err = mock.stop()
    elapsed_s = time.monotonic() - t0
    assert mock.proc.returncode == 0, err[-3000:]
    c = mock.counters(err)
    assert c["onboard_datagrams"] + c["gcs_datagrams"] == 2 * N_PER_PORT + pings, c
    want = expected.as_dict()
    want["ok"] += pings
    assert {k: c[k] for k in CODEC_KINDS} == {k: want[k] for k in CODEC_KINDS}, (c, want)
    assert c["invalid"] > 1000 and c["other_target"] > 1000, c
    assert "error handling" not in err, err[-3000:]
    records = [json.loads(line) for line in truth.read_text().splitlines()]
    states = [r for r in records if r.get("kind") == "state"]
    assert states and all(_finite(r) for r in records)
    assert all(not r["armed"] and r["mode"] == "HOLD" and r["p_ned_m"][2] == 0.0
               for r in states)
    for link in ("onboard", "gcs"):  # logged, but at most once per kind per second
        for kind in ("garbage", "bad_crc", "truncated"):
            n = sum(1 for line in err.splitlines()
                    if f"{link} link: " in line and f" {kind} in the last" in line)
            assert 1 <= n <= elapsed_s / BAD_INPUT_LOG_PERIOD_S + 2, (link, kind, n)
    print(f"flood: {2 * N_PER_PORT} datagrams + {pings} pings in {elapsed_s:.1f} s; {c}")
