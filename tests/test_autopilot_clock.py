"""companion.flight.clock: the autopilot's time now from the samples received."""

from __future__ import annotations

import numpy as np

from companion.flight.clock import AutopilotClock


def test_real_time_and_lockstep_rates_are_learned_from_jittered_arrivals() -> None:
    rng = np.random.default_rng(3)
    for speed in (1.0, 4.0):
        c = AutopilotClock()
        for k in range(300):  # 100 Hz samples of the autopilot, arriving with 0-5 ms of jitter
            boot = 10.0 + k * 0.01
            c.observe(boot, (boot - 10.0) / speed + rng.uniform(0.0, 0.005))
        assert abs(c.rate - speed) < 0.05 * speed
        w_last = (boot - 10.0) / speed
        est = c.now(w_last + 0.02)  # 20 ms of wall after the last sample was sent
        assert est is not None and abs(est - (boot + 0.02 * speed)) < 0.01 * speed


def test_late_duplicate_and_backwards_samples_do_not_move_it_back() -> None:
    c = AutopilotClock()
    c.observe(5.0, 0.0)
    c.observe(5.1, 0.1)
    before = c.now(0.15)
    c.observe(5.05, 0.15)  # reordered, older
    c.observe(5.1, 0.15)  # duplicate
    assert c.now(0.15) == before


def test_bridge_is_bounded_and_downlink_delay_is_added() -> None:
    c = AutopilotClock(max_bridge_s=0.5, downlink_delay_s=0.03)
    assert c.now(1.0) is None
    c.observe(2.0, 1.0)
    assert c.now(1.0) == 2.03
    assert c.now(100.0) == 2.0 + 0.03 + 0.5  # a vanished link: no run-away extrapolation


def test_on_the_timesync_clock_now_is_the_mapped_wall_time_within_the_bridge() -> None:
    """Issue 13: a sample's own downlink delay jitters over a radio; mapped through the TIMESYNC
    offset, "now" is the autopilot's time itself, not the newest stamp plus the time since."""
    c = AutopilotClock(max_bridge_s=0.5)
    offset = 100.0  # autopilot time = wall + 100 s
    to_remote = lambda wall: wall + offset  # noqa: E731 - the map under test
    assert c.now(1.0, to_remote) is None  # nothing heard yet
    c.observe(100.95, 1.0)  # stamped 100.95, arrived at wall 1.0: 50 ms on its way
    assert c.now(1.0, to_remote) == 101.0  # not 100.95: its 50 ms of age are known
    assert c.now(1.2, to_remote) == 101.2
    assert c.now(10.0, to_remote) == 101.5  # the bridge's bound: 0.5 s past the arrival
    c.observe(101.9, 1.05)  # a map that lags behind a sample's stamp never dates it back
    assert c.now(1.05, to_remote) == 101.9
