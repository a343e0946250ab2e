"""The fault relay: the sans-I/O model with literal times (deterministic), then real sockets."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from .relay import FaultModel, FaultProfile, RelayThread

pytestmark = pytest.mark.faults


def _model(seed: int = 0, **kw: float) -> FaultModel:
    return FaultModel(FaultProfile(**kw), np.random.default_rng(seed))


def _run(model: FaultModel, n: int, period_s: float = 0.01) -> list[tuple[float, bytes]]:
    """Push n numbered datagrams every period_s; collect (time popped, data) on a 1 ms grid."""
    out: list[tuple[float, bytes]] = []
    t_end = n * period_s + 1.0
    k = 0
    for step in range(int(t_end / 0.001) + 1):
        t = step * 0.001
        while k < n and k * period_s <= t + 1e-12:
            model.push(k * period_s, k.to_bytes(4, "big"))
            k += 1
        out.extend((t, d) for d in model.pop_due(t))
    return out


def test_no_faults_delivers_everything_at_once_in_order() -> None:
    m = _model()
    m.push(0.0, b"a")
    m.push(0.0, b"b")
    assert m.pop_due(0.0) == [b"a", b"b"]
    assert m.stats.delivered == 2 and m.pending() == 0


@pytest.mark.parametrize("loss", [0.10, 0.30])
def test_loss_rate_is_near_the_profile_and_seeded(loss: float) -> None:
    a, b = _model(1, loss=loss), _model(1, loss=loss)
    for _ in range(10_000):
        a.push(0.0, b"x")
        b.push(0.0, b"x")
    assert a.stats == b.stats
    assert abs(a.stats.lost / 10_000 - loss) < 0.02
    assert len(a.pop_due(0.0)) == 10_000 - a.stats.lost


def test_delay_holds_every_datagram_within_the_jitter_band() -> None:
    m = _model(2, delay_s=0.050, jitter_s=0.010)
    out = _run(m, 200)
    assert len(out) == 200
    lat = [t - int.from_bytes(d, "big") * 0.01 for t, d in out]
    assert min(lat) >= 0.040 - 1e-9 and max(lat) <= 0.061 + 1e-9
    assert max(lat) - min(lat) > 0.010  # the jitter is really there


def test_reordering_lets_later_datagrams_overtake() -> None:
    m = _model(3, reorder=0.2, reorder_delay_s=0.025)
    seq = [int.from_bytes(d, "big") for _, d in _run(m, 500)]
    assert sorted(seq) == list(range(500))
    overtaken = sum(1 for i in range(1, len(seq)) if seq[i] < seq[i - 1])
    assert overtaken > 50 and m.stats.reordered > 50


def test_duplication_delivers_a_second_copy() -> None:
    m = _model(4, duplicate=0.25)
    seq = [int.from_bytes(d, "big") for _, d in _run(m, 400)]
    assert len(seq) == 400 + m.stats.duplicated
    assert len(set(seq)) == 400 and 60 < m.stats.duplicated < 140


def test_blackout_drops_exactly_the_window() -> None:
    m = _model(5, blackout_start_s=1.0, blackout_s=2.0)
    seq = [int.from_bytes(d, "big") for _, d in _run(m, 500)]  # t = 0 .. 4.99 s
    assert seq == [k for k in range(500) if not 100 <= k < 300]
    assert m.stats.blacked_out == 200


def test_same_seed_same_faults_whatever_the_profile_mix() -> None:
    kw = {"loss": 0.1, "delay_s": 0.05, "jitter_s": 0.01, "reorder": 0.1, "duplicate": 0.1}
    assert _run(_model(9, **kw), 300) == _run(_model(9, **kw), 300)
    assert _run(_model(9, **kw), 300) != _run(_model(10, **kw), 300)


@pytest.mark.parametrize("bad", [{"loss": 1.5}, {"delay_s": -1.0}, {"duplicate": -0.1}])
def test_profile_rejects_nonsense(bad: dict) -> None:
    with pytest.raises(ValueError):
        FaultProfile(**bad)


@pytest.mark.integration
def test_pymavlink_heartbeat_stream_through_the_relay_both_ways() -> None:
    """200 heartbeats A -> B with 30 % loss, 50 ms delay and duplicates; B answers each; the
    counts at each end equal the relay's own tally, and every frame arrives intact."""
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    b.bind(("127.0.0.1", 0))
    a_to_b = FaultProfile(loss=0.3, delay_s=0.05, jitter_s=0.01, duplicate=0.1)
    b_to_a = FaultProfile(loss=0.1, reorder=0.2)
    mav_a = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    mav_b = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    got_b: list[int] = []
    got_a: list[int] = []
    try:
        with RelayThread(a.getsockname(), b.getsockname(), a_to_b=a_to_b, b_to_a=b_to_a,
                         seed=7) as relay:
            a.settimeout(0.002)
            b.settimeout(0.002)
            deadline = time.monotonic() + 30.0  # generous: a loaded machine must not fail it
            sent = 0
            while time.monotonic() < deadline:
                if sent < 200:
                    mav_a.seq = sent % 256
                    hb = mavlink.MAVLink_heartbeat_message(18, 8, 0, sent, 4, 3)
                    a.sendto(bytes(hb.pack(mav_a)), ("127.0.0.1", relay.a_port))
                    sent += 1
                for sock, mav, got in ((b, mav_b, got_b), (a, mav_a, got_a)):
                    try:
                        data = sock.recv(4096)
                    except TimeoutError:
                        continue
                    (msg,) = mav.parse_buffer(data)
                    assert msg.get_type() == "HEARTBEAT"
                    got.append(msg.custom_mode)
                    if sock is b:  # B echoes each heartbeat back towards A
                        reply = mavlink.MAVLink_heartbeat_message(2, 12, 0, msg.custom_mode, 4, 3)
                        b.sendto(bytes(reply.pack(mav_b)), ("127.0.0.1", relay.b_port))
                st, held = relay.snapshot()  # one consistent reading of the relay's counts
                if sent == 200 and len(got_b) == st["a_to_b"]["delivered"] and \
                        st["a_to_b"]["received"] == 200 and held == 0 and \
                        len(got_a) == st["b_to_a"]["delivered"] and \
                        st["b_to_a"]["received"] == len(got_b):
                    break
    finally:
        a.close()
        b.close()
    ab, ba = st["a_to_b"], st["b_to_a"]
    assert ab["received"] == 200 and len(got_b) == ab["delivered"]
    assert ab["delivered"] == 200 - ab["lost"] + ab["duplicated"]
    assert 30 < ab["lost"] < 90 and ab["duplicated"] > 5
    assert ba["received"] == len(got_b) and len(got_a) == ba["delivered"]
    assert ba["delivered"] == ba["received"] - ba["lost"]
    assert set(got_a) <= set(got_b) <= set(range(200))


def test_drop_land_commands_drops_only_the_first_n_landing_commands() -> None:
    mav = mavlink.MAVLink(None, 255, 191)
    land = mav.command_long_encode(1, 1, 176, 0, 1, 4, 6, 0, 0, 0, 0).pack(mav)
    offboard = mav.command_long_encode(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0).pack(mav)
    model = FaultModel(FaultProfile(drop_land_commands=2), np.random.default_rng(0))
    for i, data in enumerate((offboard, land, land, offboard, land, land)):
        model.push(0.001 * i, data)
    out = model.pop_due(1.0)
    assert out == [offboard, offboard, land, land]
    assert model.stats.land_commands_dropped == 2
