"""benchmarks/sik_tdm_wait.py: the TDM model's timing is tdm.c's, its yields behave as the
firmware's, and the profile side carries every datagram the emulator delivers."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from sik_tdm_wait import (  # noqa: E402
    TICK_S,
    UART_B_S,
    TdmTiming,
    main,
    offered_traffic,
    profile_delays,
    tdm_delays,
)

UP, DOWN = 0, 1


def test_timing_at_air_speed_64_is_tdm_init_s() -> None:
    t = TdmTiming(64)
    assert (t.ticks_per_byte, t.packet_latency, t.silence, t.window) == (9, 130, 260, 7086)
    assert t.as_dict()["round_ms"] == pytest.approx(235.1, abs=0.05)


def _one_uplink_datagram(t_offer_s: float, downlink: list[tuple[float, int, int]] = ()) -> float:
    traffic = sorted([(t_offer_s, UP, 51), *downlink])
    return tdm_delays(traffic, TdmTiming(64), phase_s=0.0)[UP][0]


def test_a_datagram_ready_when_its_window_opens_goes_at_once() -> None:
    t = TdmTiming(64)
    lat, tpb = t.packet_latency * TICK_S, t.ticks_per_byte * TICK_S
    uart = 51 / UART_B_S
    second_window_s = 2 * (t.window + t.silence) * TICK_S  # the uplink radio's next window
    offer = second_window_s - uart - 0.001  # its last byte in 1 ms before that window opens
    air = lat + (51 + t.trailer) * tpb
    assert _one_uplink_datagram(offer) == pytest.approx(0.001 + air + 2 * uart, abs=1e-6)


def test_an_idle_radio_yields_its_window_and_waits_for_the_other_to_yield() -> None:
    t = TdmTiming(64)
    window, silence = t.window * TICK_S, t.silence * TICK_S
    # the uplink radio had nothing when its first window opened: it yielded it; a datagram
    # offered 10 ms later waits for the vehicle's window, whose idle radio yields to it at once
    d = _one_uplink_datagram(0.010)
    other_opens = window + silence
    assert other_opens - 0.010 < d < other_opens - 0.010 + 0.030
    # with the vehicle's radio busy for most of its window, the wait runs on until it yields
    busy = [(0.05 + 0.004 * k, DOWN, 200) for k in range(20)]
    assert _one_uplink_datagram(0.010, busy) > d + 0.030


def test_the_profile_side_carries_the_emulator_s_deliveries() -> None:
    traffic = offered_traffic(5.0, np.random.default_rng(3))
    up, down = profile_delays(traffic, "sik57600", seed=3)
    offered_up = sum(1 for _, d, _ in traffic if d == UP)
    offered_down = len(traffic) - offered_up
    # 1 % loss each way, no queue overflow at this load
    assert 0.95 * offered_up <= len(up) <= offered_up
    assert 0.95 * offered_down <= len(down) <= offered_down
    assert min(up) > 0.010 and max(up) < 0.010 + 0.080 + 0.050  # latency + jitter + air/queue


def test_the_script_prints_both_models(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--seconds", "5"]) == 0
    out = capsys.readouterr().out
    assert "round 235.1 ms" in out
    assert out.count("| sik57600 profile") == 2 and out.count("| TDM model") == 2
