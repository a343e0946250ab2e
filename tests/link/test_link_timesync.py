"""TIMESYNC estimator: synthetic exchanges with jitter, loss and clocks at another rate."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from companion.link.timesync import TimesyncEstimator, TimesyncParams, percentiles_ms, quantile


def fly_exchanges(est: TimesyncEstimator, rng: np.random.Generator, *, n: int = 60,
                  base_s: float = 0.03, jitter_s: float = 0.02, loss: float = 0.0,
                  rate: float = 1.0, offset_s: float = 123.456, t0_s: float = 1000.0,
                  period_s: float = 1.0) -> list[float]:
    """Run ``n`` exchanges over a link with ``base_s`` + exponential jitter per direction.

    The autopilot's clock is ``rate * local + offset_s``; returns the true one-way delays.
    """
    delays = []
    for k in range(n):
        t = t0_s + k * period_s
        ts1 = est.request(t)
        up = base_s + rng.exponential(jitter_s) if jitter_s > 0 else base_s
        down = base_s + rng.exponential(jitter_s) if jitter_s > 0 else base_s
        delays.append(up)
        if rng.random() < loss or rng.random() < loss:  # request or reply lost
            continue
        tc1 = round((rate * (t + up) + offset_s) * 1e9)
        est.on_reply(tc1, ts1, t + up + down)
    return delays


def true_offset(rate: float, offset_s: float, local_s: float) -> float:
    return rate * local_s + offset_s - local_s


def test_no_exchange_no_estimate() -> None:
    est = TimesyncEstimator()
    assert est.offset_s is None and not est.synced and est.on_telemetry(1000, 5.0) is None
    assert est.summary()["rtt_ms"] == {"median": None, "p95": None, "n": 0}


def test_one_exchange_on_a_symmetric_link_gives_the_exact_offset_and_rtt() -> None:
    est = TimesyncEstimator(TimesyncParams(delay_min_samples=1))
    ts1 = est.request(10.0)
    sample = est.on_reply(round((10.0 + 0.05 + 7.0) * 1e9), ts1, 10.1)
    assert sample is not None and sample.used == "filter"
    assert sample.rtt_s == pytest.approx(0.1)
    assert est.offset_s == pytest.approx(7.0, abs=1e-9)
    # a sample stamped by the autopilot at local 10.2 s, received at 10.25 s: 50 ms old
    assert est.on_telemetry(round((10.2 + 7.0) * 1000), 10.25) == pytest.approx(0.05, abs=1e-6)


def test_no_telemetry_delay_before_the_clock_rate_is_known() -> None:
    """One sample has no skew: against a clock at twice the rate it would drift 1 s per s."""
    est = TimesyncEstimator()
    fly_exchanges(est, np.random.default_rng(0), n=2, jitter_s=0.0, rate=2.0)
    assert est.on_telemetry(int((2.0 * 1003.0 + 123.456) * 1000), 1003.03) is None
    fly_exchanges(est, np.random.default_rng(0), n=1, jitter_s=0.0, rate=2.0, t0_s=1002.0)
    d = est.on_telemetry(int((2.0 * 1003.0 + 123.456) * 1000), 1003.03)
    assert d == pytest.approx(0.03, abs=2e-3)


def test_reply_to_nothing_pending_is_counted_not_used() -> None:
    est = TimesyncEstimator()
    ts1 = est.request(1.0)
    assert est.on_reply(5_000_000_000, ts1 + 1, 1.1) is None  # not ours
    assert est.on_reply(5_000_000_000, ts1, 1.1) is not None
    assert est.on_reply(5_000_000_000, ts1, 1.2) is None  # duplicate of the same reply
    assert est.unmatched == 2 and est.answered == 1


def test_rtt_outlier_is_kept_out_of_the_offset() -> None:
    est = TimesyncEstimator()
    rng = np.random.default_rng(0)
    fly_exchanges(est, rng, n=10, jitter_s=0.0, offset_s=5.0)
    before = est.offset_s
    ts1 = est.request(2000.0)
    # 1 s up, 0 down: a naive sample would be 0.5 s off
    sample = est.on_reply(round((2001.0 + 5.0) * 1e9), ts1, 2001.0)
    assert sample is not None and sample.used == "high_rtt"
    assert est.offset_s == before


def test_a_clock_jump_resets_the_filter_after_consecutive_deviations() -> None:
    est = TimesyncEstimator()
    rng = np.random.default_rng(1)
    fly_exchanges(est, rng, n=12, jitter_s=0.0, offset_s=50.0)
    assert est.converged
    fly_exchanges(est, rng, n=12, jitter_s=0.0, offset_s=-3.0, t0_s=2000.0)  # autopilot rebooted
    assert est.resets == 1
    assert est.offset_s == pytest.approx(true_offset(1.0, -3.0, 2011.0), abs=1e-3)


@settings(max_examples=40, deadline=None)
@example(seed=410, base_ms=1.0, jitter_ms=4.0, loss=0.0, rate=2.0)  # failed CI on the old bound
@given(seed=st.integers(0, 10_000), base_ms=st.floats(1.0, 150.0),
       jitter_ms=st.floats(0.0, 40.0), loss=st.floats(0.0, 0.4),
       rate=st.sampled_from([1.0, 1.0 + 2e-5, 2.0, 4.0]))
def test_offset_rtt_and_delay_stay_close_under_jitter_and_loss(
        seed: int, base_ms: float, jitter_ms: float, loss: float, rate: float) -> None:
    """The offset error is bounded by the delays' asymmetry the gate lets through.

    The bound is the measured tail, with margin: over 30 000 runs drawn from these ranges the
    error at the newest exchange stayed within 0.87 of 1.2 x jitter x rate + 2 ms; the bound
    of before, 0.6 x jitter x rate + 1 ms, was passed by 0.17 % of them (at 40 examples a run,
    about one CI run in 15 failed: the pinned example, 6.7 ms against 5.8 ms)."""
    est = TimesyncEstimator()
    rng = np.random.default_rng(seed)
    fly_exchanges(est, rng, n=80, base_s=base_ms / 1e3, jitter_s=jitter_ms / 1e3, loss=loss,
                  rate=rate)
    if est.answered < 10:  # 40 % loss both ways can starve a run; nothing to judge
        return
    t_end = 1000.0 + 79.0
    err = abs(est.local_to_remote(t_end) - (rate * t_end + 123.456))
    assert err <= 1.2 * jitter_ms / 1e3 * rate + 2e-3, err
    assert est.clock_rate == pytest.approx(rate, rel=0.02, abs=2e-3)
    med = est.summary()["rtt_ms"]["median"]
    assert 2 * base_ms - 1e-6 <= med <= 2 * base_ms + 4 * jitter_ms + 1e-6
    # one-way delay of telemetry stamped now and received base + jitter later
    d = est.on_telemetry(int((rate * t_end + 123.456) * 1000), t_end + base_ms / 1e3)
    assert d is not None and abs(d - base_ms / 1e3) <= err / rate + 2e-3


def test_beats_a_fixed_10_ms_rtt_gate_over_a_radio() -> None:
    """MAVROS / PX4 drop every sample with RTT > 10 ms: over 2 x 60 ms they never sync."""
    est = TimesyncEstimator()
    fly_exchanges(est, np.random.default_rng(3), n=30, base_s=0.06, jitter_s=0.03, loss=0.2)
    assert est.converged
    fixed_gate_samples = [r for r in est.rtts_s if r < 0.010]
    assert not fixed_gate_samples


def test_adaptive_gate_beats_the_plain_mean_on_a_congested_downlink() -> None:
    """Queueing on one direction biases every sample; the least-queued ones the least."""
    rng = np.random.default_rng(7)
    est = TimesyncEstimator()
    samples = []
    for k in range(100):
        t = 1000.0 + k
        ts1 = est.request(t)
        up, down = 0.02 + rng.exponential(0.002), 0.02 + rng.pareto(1.5) * 0.01
        s = est.on_reply(round((t + up + 9.0) * 1e9), ts1, t + up + down)
        assert s is not None
        samples.append(s.offset_sample_s)
    mean_err = abs(np.mean(samples) - 9.0)
    ours = abs(est.offset_s - 9.0)
    assert ours < 0.5 * mean_err


def test_helpers() -> None:
    assert quantile([3, 1, 2], 0.5) == 2 and quantile([1.0], 0.95) == 1.0
    assert percentiles_ms([0.001, 0.002, 0.003]) == {"median": 2.0, "p95": 3.0, "n": 3}
    with pytest.raises(ValueError):
        TimesyncParams(gate_quantile=0.0)


def test_uplink_delay_and_telemetry_age_add_up_to_the_round_trip_on_an_asymmetric_link() -> None:
    """Issue 13: the one-way split TIMESYNC makes is off by half the asymmetry, but the uplink's
    delay and a sample's age are mapped with the same offset line, so they always add up to the
    true round trip: what a command decided on a sample needs to land (flight/clock.py)."""
    est = TimesyncEstimator(TimesyncParams(period_s=0.25))
    up, down, offset = 0.02, 0.06, 50.0
    assert est.uplink_recent_s is None
    for k in range(40):
        t = 10.0 + 0.25 * k
        ts1 = est.request(t)
        est.on_reply(round((t + up + offset) * 1e9), ts1, t + up + down)
        if k == 2:
            assert est.uplink_recent_s is None  # not before the offset has converged
    assert est.converged
    sent = 20.0  # a state sample stamped on the autopilot at local 20.0, received 60 ms later
    age = est.on_telemetry(round((sent + offset) * 1000.0), sent + down)
    assert age is not None and est.uplink_recent_s is not None
    assert est.uplink_recent_s == pytest.approx(0.04, abs=1e-3)  # (up + down) / 2: the split
    assert age + est.uplink_recent_s == pytest.approx(up + down, abs=2e-3)

