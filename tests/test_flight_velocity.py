"""The vehicle's velocity made consistent with its position (companion/flight/velocity.py)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.flight.velocity import VelocityBias, consistent_velocity

DT = 0.045  # PX4's state through a SiK radio: ~22 Hz


def fly(tau_s: float, v_sent, p_true, n: int = 400):
    """Feed samples k * DT; returns the velocities flown on and the last state."""
    s: VelocityBias | None = None
    out = []
    for k in range(n):
        t = k * DT
        s, v = consistent_velocity(s, tau_s, t, p_true(t), v_sent(t))
        out.append((t, v))
    return out, s


def circle(t: float) -> tuple[float, float, float]:
    return (math.sin(t), math.cos(t), -2.0 - 0.5 * math.sin(t))


def circle_v(t: float) -> tuple[float, float, float]:
    return (math.cos(t), -math.sin(t), -0.5 * math.cos(t))


def test_a_consistent_velocity_passes_unchanged() -> None:
    out, s = fly(1.0, circle_v, circle)
    assert s is not None and max(abs(b) for b in s.bias_m_s) < 2e-3  # the trapezoid's own error
    t, v = out[-1]
    assert math.dist(v, circle_v(t)) < 2e-3


def test_a_velocity_biased_against_the_position_is_taken_back_to_the_position_s_rate() -> None:
    """EKF2's velocity 0.2 m/s off the rate of its own position (measured: 0.1-0.3 m/s)."""
    bias = (0.2, -0.15, 0.05)
    out, s = fly(1.0, lambda t: tuple(circle_v(t)[i] + bias[i] for i in range(3)), circle)
    assert s is not None
    assert s.bias_m_s == pytest.approx(tuple(-b for b in bias), abs=3e-3)
    t, v = out[-1]
    assert math.dist(v, circle_v(t)) < 3e-3
    t5, v5 = out[round(5.0 / DT)]  # after 5 tau the bias is 99 % gone
    assert math.dist(v5, circle_v(t5)) < 0.02


def test_fast_velocity_content_passes_the_position_s_differences_do_not() -> None:
    """Above 1 / tau the autopilot's velocity is flown as sent: a 5 Hz wiggle in v that the
    position does not show (noise of a 45 ms difference would be far larger) stays in v."""
    wiggle = lambda t: 0.05 * math.sin(2 * math.pi * 5.0 * t)  # noqa: E731
    out, _ = fly(1.0, lambda t: (circle_v(t)[0] + wiggle(t), *circle_v(t)[1:]), circle)
    tail = out[-100:]
    kept = [v[0] - circle_v(t)[0] for t, v in tail]
    sent = [wiggle(t) for t, _ in tail]
    assert sum(a * b for a, b in zip(kept, sent)) / sum(b * b for b in sent) == pytest.approx(1.0, abs=0.05)


def test_first_sample_repeat_and_gap_keep_the_bias_and_learn_nothing() -> None:
    s, v = consistent_velocity(None, 1.0, 10.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert v == (1.0, 0.0, 0.0) and s.bias_m_s == (0.0, 0.0, 0.0)
    s = s._replace(bias_m_s=(0.1, 0.0, 0.0))
    again, v = consistent_velocity(s, 1.0, 10.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert again == s and v == pytest.approx((1.1, 0.0, 0.0))
    # 3 s later and 30 m away (a lost stream, an EKF reset): no 10 m/s residual is learned
    later, v = consistent_velocity(s, 1.0, 13.0, (30.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert later.bias_m_s == (0.1, 0.0, 0.0) and later.t_s == 13.0
    back, _ = consistent_velocity(later, 1.0, 2.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # reboot
    assert back.bias_m_s == (0.1, 0.0, 0.0) and back.t_s == 2.0


@given(st.lists(st.tuples(st.floats(0.001, 0.2), st.floats(-3, 3), st.floats(-3, 3)),
                min_size=2, max_size=60))
def test_the_bias_stays_within_the_residuals_it_was_fed(steps) -> None:
    """A low-pass: never beyond the largest residual (no overshoot, no blow-up).  The position
    moves at up to 3 m/s against a velocity of up to 3 m/s: residuals both sides of the reset
    bound."""
    s: VelocityBias | None = None
    t = 0.0
    p = 0.0
    worst = 0.0
    prev = None
    for dt, rate, v in steps:
        t += dt
        p += rate * dt
        if prev is not None:
            worst = max(worst, abs((p - prev[0]) / dt - 0.5 * (v + prev[1])))
        s, out = consistent_velocity(s, 1.0, t, (p, 0.0, 0.0), (v, 0.0, 0.0))
        prev = (p, v)
        assert math.isfinite(out[0])
        assert abs(s.bias_m_s[0]) <= worst + 1e-9


@pytest.mark.parametrize("tau_s", [0.0, 0.5])
def test_the_flight_core_flies_on_the_consistent_velocity_only_when_asked(tau_s: float) -> None:
    """[vehicle] velocity_bias_tau_s reaches the flight core: fed positions moving at 1 m/s north
    with a velocity that says 1.2 m/s, it holds 1.0 m/s after 3 s with the filter, 1.2 without."""
    from companion.config import load_config, replace_section
    from companion.flight import FlightCore
    from companion.flight.options import FlightOptions
    from companion.link import events as ev

    cfg = replace_section(load_config("configs/px4_sitl_sik.toml"), "vehicle",
                          velocity_bias_tau_s=tau_s)
    core = FlightCore(cfg, FlightOptions(duration_s=1.0, settle_s=0.2))
    for k in range(int(3.0 / DT)):
        t = k * DT
        core.feed(ev.LocalPosition(1000 + round(t * 1000), (t, 0.0, -2.0), (1.2, 0.0, 0.0)))
    assert core._pos is not None
    assert core._pos.v_ned_m_s[0] == pytest.approx(1.2 if tau_s == 0.0 else 1.0, abs=0.01)


def test_a_position_reset_is_not_learnt_as_velocity() -> None:
    """EKF2 moving its position 5 m in one sample (a GNSS reset) is a residual of ~110 m/s: the
    bias keeps what it had instead of putting ~10 m/s into the velocity for tau."""
    _, s = fly(0.5, circle_v, circle, n=100)
    assert s is not None
    t = s.t_s + DT
    jumped = tuple(circle(t)[i] + (5.0, 0.0, 0.0)[i] for i in range(3))
    after, v = consistent_velocity(s, 0.5, t, jumped, circle_v(t))  # type: ignore[arg-type]
    assert after.bias_m_s == s.bias_m_s
    assert math.dist(v, circle_v(t)) < 2e-3


def test_a_velocity_at_the_message_bound_stays_within_it() -> None:
    s = VelocityBias(0.0, (0.0, 0.0, 0.0), (999.9, 0.0, 0.0), (0.5, 0.0, 0.0))
    _, v = consistent_velocity(s, 1.0, 0.05, (50.0, 0.0, 0.0), (999.9, 0.0, 0.0))
    assert v[0] == 1000.0  # companion.link.events.MAX_SPEED_M_S: a LocalPosition can carry it
