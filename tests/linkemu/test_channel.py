"""The link emulator's sans-I/O core with literal times: capacity, half-duplex sharing, tail
drop, ordering under jitter, Gilbert-Elliott statistics, seeding, RADIO_STATUS."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from companion.linkemu.channel import DOWNLINK, UPLINK, LinkChannel, seeded_rngs
from companion.linkemu.profile import (
    DirectionProfile,
    LinkProfile,
    LinkSection,
    RadioStatusConfig,
)

IDEAL = DirectionProfile(queue_bytes=0, latency_ms=0.0, jitter_ms=0.0, loss=0.0)


def _profile(capacity: float = 0.0, duplex: str = "full", up: DirectionProfile = IDEAL,
             down: DirectionProfile | None = None,
             status: RadioStatusConfig = RadioStatusConfig()) -> LinkProfile:
    return LinkProfile("test", LinkSection(capacity, duplex), up, up if down is None else down,
                       status)


def _channel(seed: int = 0, **kw: object) -> LinkChannel:
    return LinkChannel(_profile(**kw), seeded_rngs(seed))  # type: ignore[arg-type]


def _drive(ch: LinkChannel, pushes: list[tuple[float, int, bytes]], t_end: float,
           step: float = 0.0005) -> list[tuple[float, int, bytes]]:
    """Push (t, direction, data) in time order, poll on a grid: [(t popped, direction, data)]."""
    out: list[tuple[float, int, bytes]] = []
    k = 0
    for i in range(int(round(t_end / step)) + 1):
        t = i * step
        while k < len(pushes) and pushes[k][0] <= t + 1e-12:
            ch.push(pushes[k][1], pushes[k][2], pushes[k][0])
            k += 1
        out.extend((t, d, data) for d, data in ch.pop_due(t))
    return out


def _numbered(n: int, period_s: float, direction: int = UPLINK,
              size: int = 10) -> list[tuple[float, int, bytes]]:
    return [(i * period_s, direction, i.to_bytes(4, "big") + bytes(size - 4)) for i in range(n)]


def test_ideal_link_delivers_at_once_in_order() -> None:
    ch = _channel()
    ch.push(UPLINK, b"a", 0.0)
    ch.push(DOWNLINK, b"b", 0.0)
    ch.push(UPLINK, b"c", 0.0)
    assert ch.pop_due(0.0) == [(UPLINK, b"a"), (DOWNLINK, b"b"), (UPLINK, b"c")]
    assert ch.next_due_s() is None and ch.pending() == 0
    assert ch.counts[UPLINK].carried == 2 and ch.counts[DOWNLINK].carried_bytes == 1


def test_latency_holds_a_datagram_exactly_that_long() -> None:
    ch = _channel(up=replace(IDEAL, latency_ms=100.0))
    ch.push(UPLINK, b"x", 1.0)
    assert ch.pop_due(1.0999) == []
    assert ch.next_due_s() == pytest.approx(1.1)
    assert ch.pop_due(1.1) == [(UPLINK, b"x")]


def test_capacity_spaces_datagrams_by_their_air_time() -> None:
    """100-byte datagrams at 1000 B/s: one every 0.1 s, whatever arrives at once."""
    ch = _channel(capacity=1000.0)
    for _ in range(5):
        ch.push(UPLINK, bytes(100), 0.0)
    times = [t for t, _, _ in _drive(ch, [], 1.0)]
    assert times == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5], abs=6e-4)  # the 0.5 ms poll grid
    assert ch.counts[UPLINK].air_s == pytest.approx(0.5)


def test_throughput_never_exceeds_capacity_under_overload() -> None:
    ch = _channel(capacity=2000.0)
    out = _drive(ch, _numbered(400, 0.005, size=50), 3.0)  # 10 000 B/s offered for 2 s
    carried = sum(len(d) for t, _, d in out if t <= 2.0)
    assert carried <= 2000.0 * 2.0 + 50
    assert carried >= 2000.0 * 2.0 - 100  # work conserving: the air never idles with a queue


def test_full_duplex_directions_do_not_share_air_time() -> None:
    ch = _channel(capacity=1000.0, duplex="full")
    ch.push(UPLINK, bytes(100), 0.0)
    ch.push(DOWNLINK, bytes(100), 0.0)
    assert [d for _, d, _ in _drive(ch, [], 0.1)] == [UPLINK, DOWNLINK]  # both by 0.1 s


def test_half_duplex_shares_one_air_time_budget() -> None:
    ch = _channel(capacity=1000.0, duplex="half")
    ch.push(UPLINK, bytes(100), 0.0)
    ch.push(DOWNLINK, bytes(100), 0.0)
    out = _drive(ch, [], 0.5)
    assert [round(t, 6) for t, _, _ in out] == [0.1, 0.2]
    assert {d for _, d, _ in out} == {UPLINK, DOWNLINK}


def test_half_duplex_alternates_when_both_sides_wait() -> None:
    """A downlink flood does not starve the uplink: turns alternate, as TDM gives each side its
    window."""
    ch = _channel(capacity=1000.0, duplex="half")
    for _ in range(10):
        ch.push(DOWNLINK, bytes(100), 0.0)
    for _ in range(3):
        ch.push(UPLINK, bytes(100), 0.0)
    order = [d for _, d, _ in _drive(ch, [], 2.0)]
    assert order[:7] == [DOWNLINK, UPLINK, DOWNLINK, UPLINK, DOWNLINK, UPLINK, DOWNLINK]
    assert len(order) == 13


def test_queue_limit_tail_drops_what_does_not_fit() -> None:
    """Queue of 250 B at 1000 B/s: of 5 datagrams of 100 B offered at once, 2 fit (the one on
    air counts until it has left); the rest are dropped, counted by cause and bytes."""
    ch = _channel(capacity=1000.0, up=replace(IDEAL, queue_bytes=250))
    for _ in range(5):
        ch.push(UPLINK, bytes(100), 0.0)
    c = ch.counts[UPLINK]
    assert c.dropped["queue"] == 3 and c.dropped_bytes == 300 and c.peak_queue_bytes == 200
    ch.push(UPLINK, bytes(100), 0.1)  # the first has left: room again
    assert c.dropped["queue"] == 3
    assert len(_drive(ch, [], 1.0)) == 3


def test_jitter_never_reorders_within_a_direction() -> None:
    ch = _channel(seed=3, up=replace(IDEAL, latency_ms=20.0, jitter_ms=50.0))
    out = _drive(ch, _numbered(300, 0.002), 2.0)
    seq = [int.from_bytes(d[:4], "big") for _, _, d in out]
    assert seq == list(range(300))
    delays = [t - i * 0.002 for (t, _, _), i in zip(out, seq, strict=True)]
    assert min(delays) >= 0.020 - 1e-9 and max(delays) <= 0.0705 + 1e-9
    assert max(delays) - min(delays) > 0.020  # the jitter is really there (in order: compressed)


@pytest.mark.parametrize("loss", [0.05, 0.3])
def test_random_loss_rate_is_near_the_profile(loss: float) -> None:
    ch = _channel(seed=1, up=replace(IDEAL, loss=loss))
    for i in range(20_000):
        ch.push(UPLINK, b"x", i * 1e-3)
    got = len(ch.pop_due(100.0))
    assert ch.counts[UPLINK].dropped["loss"] == 20_000 - got
    assert abs((20_000 - got) / 20_000 - loss) < 0.015


def test_gilbert_elliott_loss_comes_in_bursts_of_the_expected_length() -> None:
    """enter 0.02, exit 0.2, loss 1 in bad: stationary loss 0.02/0.22 = 9.1 %, mean burst
    1/0.2 = 5 datagrams; random loss of the same mean would give bursts of ~1.1."""
    prof = replace(IDEAL, burst_p_enter=0.02, burst_p_exit=0.2, burst_loss_bad=1.0)
    ch = _channel(seed=5, up=prof)
    n = 50_000
    for i in range(n):
        ch.push(UPLINK, i.to_bytes(4, "big"), i * 1e-4)
    got = {int.from_bytes(d, "big") for _, d in ch.pop_due(100.0)}
    lost = [i not in got for i in range(n)]
    rate = sum(lost) / n
    runs, run = [], 0
    for x in lost:
        if x:
            run += 1
        elif run:
            runs.append(run)
            run = 0
    assert abs(rate - 0.02 / 0.22) < 0.015
    assert 4.0 < sum(runs) / len(runs) < 6.0
    assert ch.counts[UPLINK].dropped["burst"] == sum(lost)


def test_lost_datagrams_still_use_air_time() -> None:
    ch = _channel(capacity=1000.0, up=replace(IDEAL, loss=1.0))
    ch.push(UPLINK, bytes(100), 0.0)
    ch.push(UPLINK, bytes(100), 0.0)
    assert _drive(ch, [], 1.0) == []
    assert ch.counts[UPLINK].air_s == pytest.approx(0.2) and ch.counts[UPLINK].dropped["loss"] == 2


def test_same_seed_same_timing_same_result_and_another_seed_differs() -> None:
    prof = replace(IDEAL, queue_bytes=400, latency_ms=30.0, jitter_ms=40.0, loss=0.05,
                   burst_p_enter=0.02, burst_p_exit=0.3, burst_loss_bad=0.9)
    pushes = sorted(_numbered(300, 0.004) + _numbered(300, 0.003, DOWNLINK, size=40))

    def run(seed: int) -> list[tuple[float, int, bytes]]:
        return _drive(_channel(seed=seed, capacity=8000.0, duplex="half", up=prof), pushes, 2.0)

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_radio_status_reports_free_buffer_and_error_counts_each_period() -> None:
    status = RadioStatusConfig(enabled=True, period_s=1.0, rssi=150, remrssi=140)
    ch = _channel(capacity=100.0, up=replace(IDEAL, queue_bytes=1000, loss=1.0), status=status)
    assert ch.next_due_s() == pytest.approx(1.0)
    assert ch.radio_status_due(0.99) == []
    for _ in range(5):
        ch.push(UPLINK, bytes(100), 0.995)  # 500 B queued at 100 B/s
    (rs,) = ch.radio_status_due(1.0)
    assert rs.txbuf_free_pct == 50 and rs.rssi == 150 and rs.remrssi == 140
    assert rs.rxerrors == 0  # the first is still on air
    assert ch.radio_status_due(1.5) == []
    ch.pop_due(2.1)
    (rs2,) = ch.radio_status_due(2.1)
    assert rs2.rxerrors == 1 and rs2.txbuf_free_pct == 60  # 1 left at 1.995; 4 of 5 waiting or on air


def test_time_never_runs_backwards() -> None:
    ch = _channel(capacity=1000.0)
    ch.push(UPLINK, bytes(100), 1.0)
    ch.push(UPLINK, bytes(100), 0.5)  # a late caller: taken as now
    assert len(ch.pop_due(1.25)) == 2 and np.isfinite(ch.counts[UPLINK].air_s)


def test_air_time_counted_never_exceeds_the_time_elapsed() -> None:
    """A saturated half-duplex link: the air time reported at any moment is what was sent by
    then (a datagram half on air is not counted whole), so the share never passes 100 %."""
    ch = _channel(capacity=1000.0, duplex="half")
    for _ in range(3):
        ch.push(UPLINK, bytes(100), 0.0)
        ch.push(DOWNLINK, bytes(100), 0.0)
    for t in (0.05, 0.15, 0.35, 0.65):
        ch.pop_due(t)
        assert ch.counts[UPLINK].air_s + ch.counts[DOWNLINK].air_s <= t + 1e-12
    assert ch.counts[UPLINK].air_s + ch.counts[DOWNLINK].air_s == pytest.approx(0.6)
