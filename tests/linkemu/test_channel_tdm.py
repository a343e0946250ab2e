"""The link emulator's SiK TDM schedule (``[link] air = "tdm"``), with literal times: tdm.c's
timing, the windows, bundling, yields and the bonus, the UARTs, seeding, the profile's checks."""

from __future__ import annotations

from dataclasses import replace

import pytest

from companion.config import ConfigError
from companion.linkemu.channel import DOWNLINK, UPLINK, LinkChannel, seeded_rngs
from companion.linkemu.profile import (
    DirectionProfile,
    LinkProfile,
    LinkSection,
    RadioStatusConfig,
    load_profile,
    profile_from_dict,
)
from companion.linkemu.tdm import TdmTiming

UART = 5760.0
T = TdmTiming.from_air_rate(64)
NO_LOSS = DirectionProfile(queue_bytes=2048, latency_ms=1.0, jitter_ms=0.0, loss=0.0)


def _channel(seed: int = 0) -> LinkChannel:
    link = LinkSection(UART, "half", air="tdm", tdm_air_rate_kbit_s=64, serial_bytes_s=UART)
    return LinkChannel(LinkProfile("tdm", link, NO_LOSS, NO_LOSS, RadioStatusConfig()),
                       seeded_rngs(seed))


def _run(ch: LinkChannel, pushes: list[tuple[float, int, bytes]]) -> dict[bytes, float]:
    """Push (t, direction, data) in time order, pop at every due time: {data: delivered at}."""
    out: dict[bytes, float] = {}
    pending = sorted(pushes)
    while pending or ch.pending():
        nxt = ch.next_due_s()
        if not pending and nxt is not None and nxt > 60.0:  # stuck: let the assertions say so
            break
        if pending and (nxt is None or pending[0][0] <= nxt):
            t, d, data = pending.pop(0)
            ch.push(d, data, t)
            continue
        assert nxt is not None
        out.update((data, nxt) for _, data in ch.pop_due(nxt))
    return out


def _window_start(ch: LinkChannel, k: int) -> float:
    assert ch.tdm_phase_s is not None
    return ch.tdm_phase_s + k * (T.window_s + T.silence_s)


def test_timing_is_tdm_init_s() -> None:
    assert (T.ticks_per_byte, T.packet_latency, T.window, T.silence) == (9, 130, 7086, 260)
    assert T.round_s == pytest.approx(0.235072)
    assert TdmTiming.from_air_rate(250).window == 3 * (52 + 248 * 3)  # 38 ms at the top rate
    assert TdmTiming.from_air_rate(2).window == 131 * 62  # capped by MAX_WINDOW's 131 ms
    short = TdmTiming.from_air_rate(64, max_window_ms=33)  # the latency knob
    assert short.window == 33 * 62 and short.max_payload == (33 * 62 - 130) // 9 == 212


def test_a_datagram_ready_as_its_radio_s_window_opens_goes_at_once() -> None:
    ch = _channel()
    w2 = _window_start(ch, 2)  # the companion's radio's second window
    t_in = w2 - 51 / UART - 0.0005  # its last byte reaches the radio 0.5 ms before
    got = _run(ch, [(t_in, UPLINK, b"u" * 51)])
    assert got[b"u" * 51] == pytest.approx(w2 + T.packet_air_s(51) + 51 / UART + 0.001)


def test_an_idle_window_is_given_up_and_a_later_datagram_waits_for_the_other_radio_s() -> None:
    ch = _channel()
    w2, w3 = _window_start(ch, 2), _window_start(ch, 3)
    # both radios idle when window 2 opened: silent to its end; offered 20 ms into it, the
    # datagram goes when the vehicle's radio (window 3) yields, after its zero-length packet
    got = _run(ch, [(w2 + 0.020, UPLINK, b"u" * 51)])
    expect = w3 + T.packet_air_s(0) + T.packet_air_s(51) + 51 / UART + 0.001
    assert got[b"u" * 51] == pytest.approx(expect)


def test_what_reached_the_radio_goes_in_one_air_packet_then_out_over_the_far_uart() -> None:
    ch = _channel()
    w3 = _window_start(ch, 3)  # the vehicle's radio's window
    msgs = [bytes([i]) * 40 for i in range(3)]
    got = _run(ch, [(w3 - 0.05 + 0.001 * i, DOWNLINK, m) for i, m in enumerate(msgs)])
    end = w3 + T.packet_air_s(120)  # one packet of 120 B
    assert [got[m] for m in msgs] == pytest.approx(
        [end + (i + 1) * 40 / UART + 0.001 for i in range(3)])


def test_the_bonus_waits_until_the_busy_owner_has_sent_its_queue() -> None:
    ch = _channel()
    w3 = _window_start(ch, 3)
    down = [(w3 - 0.2 + 0.001 * i, DOWNLINK, bytes([i]) * 200) for i in range(8)]  # 1600 B
    up = (w3 + 0.001, UPLINK, b"u" * 51)
    got = _run(ch, [*down, up])
    # 1600 B need 7 packets of <= 248 B (about 37 ms each with the gap): the window holds 3;
    # the uplink datagram is not sent in window 3 at all, but in the companion's window 4
    w4 = _window_start(ch, 4)
    assert got[b"u" * 51] == pytest.approx(w4 + T.packet_air_s(51) + 51 / UART + 0.001)
    first_down = min(got[d[2]] for d in down)
    assert first_down < w3 + 0.05


def test_uplink_waits_span_the_round_for_an_event_stream() -> None:
    ch = _channel(seed=5)
    t0 = 1.0
    pushes = [(t0 + 0.083 * i, UPLINK, i.to_bytes(2, "little") * 25) for i in range(200)]
    got = _run(ch, pushes)
    waits = sorted(got[data] - t for t, _, data in pushes)
    assert len(waits) == 200
    assert waits[0] > T.packet_air_s(50) + 50 / UART  # never faster than air + both UARTs
    assert waits[-1] < T.round_s + 0.05  # never more than a round and a packet
    assert waits[len(waits) // 2] > 0.03  # typically a wait for the next window


def test_same_seed_same_schedule_other_seed_other_phase() -> None:
    pushes = [(0.01 * i, i % 2, bytes([i % 251]) * 30) for i in range(300)]
    a, b, c = (_run(_channel(seed), list(pushes)) for seed in (1, 1, 2))
    assert a == b and a != c
    assert _channel(1).tdm_phase_s != _channel(2).tdm_phase_s


def test_counts_balance_and_air_time_never_exceeds_the_elapsed_time() -> None:
    ch = _channel(seed=3)
    pushes = [(0.002 * i, DOWNLINK, bytes([i % 251]) * 60) for i in range(2000)]  # 30 kB/s
    _run(ch, pushes)
    c = ch.counts[DOWNLINK]
    assert c.received == 2000 and c.carried + sum(c.dropped.values()) == 2000
    assert c.dropped["queue"] > 0  # far more than the radio can carry: tail drop
    assert c.air_s <= 4.0 + T.round_s


def test_the_shipped_profile_and_its_checks() -> None:
    p = load_profile("sik57600_tdm")
    assert p.link.air == "tdm" and p.link.duplex == "half" and p.uplink.jitter_ms == 0.0
    plain = {"link": {"capacity_bytes_s": 5760, "duplex": "full", "air": "tdm"},
             "uplink": {"queue_bytes": 0, "latency_ms": 0, "jitter_ms": 0, "loss": 0},
             "downlink": {"queue_bytes": 0, "latency_ms": 0, "jitter_ms": 0, "loss": 0}}
    with pytest.raises(ConfigError, match="duplex"):
        profile_from_dict(plain, "x")
    plain["link"] = {**plain["link"], "duplex": "half", "tdm_air_rate_kbit_s": 1000}
    with pytest.raises(ConfigError, match="AIR_SPEED"):
        profile_from_dict(plain, "x")
    plain["link"] = {**plain["link"], "tdm_air_rate_kbit_s": 64, "tdm_max_window_ms": 5}
    with pytest.raises(ConfigError, match="MAX_WINDOW"):
        profile_from_dict(plain, "x")
    plain["link"] = {**plain["link"], "tdm_max_window_ms": 33, "air": "radio"}
    with pytest.raises(ConfigError, match="air"):
        profile_from_dict(plain, "x")
    assert replace(p.link, air="queue").air == "queue"


def test_a_datagram_larger_than_any_packet_goes_in_pieces_and_arrives_whole() -> None:
    ch = _channel()
    w2 = _window_start(ch, 2)
    big = b"b" * 280  # a MAVLink 2 frame's largest: more than the 248 B of one air packet
    t_in = w2 - 280 / UART - 0.0005
    got = _run(ch, [(t_in, UPLINK, big), (t_in + 0.0001, UPLINK, b"s" * 20)])
    first_end = w2 + T.packet_air_s(248)
    second_end = first_end + T.packet_latency_s + T.packet_air_s(32 + 20)
    assert got[big] == pytest.approx(second_end + 280 / UART + 0.001)
    assert got[b"s" * 20] == pytest.approx(second_end + 300 / UART + 0.001)  # behind it, in order
    assert ch.counts[UPLINK].carried == 2 and ch.pending() == 0


def test_a_datagram_that_fits_a_packet_but_not_the_window_s_tail_waits_for_the_next() -> None:
    ch = _channel()
    w2, w3 = _window_start(ch, 2), _window_start(ch, 3)
    # three 240 B datagrams ready as the window opens: a packet each (39 ms with its gap); the
    # third would end past the 113 ms window, so it goes when the idle vehicle's radio yields
    msgs = [bytes([i]) * 240 for i in range(3)]
    t_in = w2 - 3 * 240 / UART - 0.0005
    got = _run(ch, [(t_in + 0.0001 * i, UPLINK, m) for i, m in enumerate(msgs)])
    step = T.packet_air_s(240) + T.packet_latency_s
    assert got[msgs[0]] == pytest.approx(w2 + T.packet_air_s(240) + 240 / UART + 0.001)
    # the far UART needs 42 ms for 240 B, longer than a packet: the second waits behind the first
    out_1 = max(w2 + step + T.packet_air_s(240), got[msgs[0]] - 0.001) + 240 / UART
    assert got[msgs[1]] == pytest.approx(out_1 + 0.001)
    assert got[msgs[2]] == pytest.approx(w3 + T.packet_air_s(0) + T.packet_air_s(240)
                                         + 240 / UART + 0.001)
