"""The state predictor (companion/core/predictor.py) against the plant it models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.core import predictor as pr
from companion.core.controller import Measurement
from sitl_mock import dynamics

MASS = 0.5


def _params(delay_s: float, tau_s: float, horizon_s: float | None = None,
            substep_s: float = 0.005) -> pr.PredictorParams:
    return pr.PredictorParams(delay_s=delay_s, rate_tau_s=tau_s, thrust_tau_s=0.0, m_o_kg=MASS,
                              g_m_s2=9.81, horizon_s=delay_s if horizon_s is None else horizon_s,
                              substep_s=substep_s)


def test_zero_horizon_returns_the_measurement() -> None:
    p = _params(0.0, 0.0)
    s = pr.advance(p, pr.initial_state(), 1.0)
    r = dynamics.IDENTITY
    assert pr.predict(p, s, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), r, (0.0, 0.0, 0.0)) == \
        ((1.0, 2.0, 3.0), (0.1, 0.2, 0.3), r)


def test_hover_command_predicts_rest() -> None:
    p = _params(0.05, 0.02)
    s = pr.record_command(pr.initial_state(), pr.Command(0.0, (0.0, 0.0, 0.0), MASS * 9.81))
    s = pr.advance(p, s, 1.0)
    pos, vel, _ = pr.predict(p, s, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), dynamics.IDENTITY,
                             (0.0, 0.0, 0.0))
    assert pos == pytest.approx((0.0, 0.0, -2.0), abs=1e-12)
    assert vel == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_commands_already_sent_act_after_the_delay_only() -> None:
    """A roll command sent at t = 1.0 with D = 0.1 has not acted at 1.05 and acts by 1.2."""
    p = _params(0.1, 0.0, horizon_s=0.0)
    s = pr.record_command(pr.initial_state(), pr.Command(0.0, (0.0, 0.0, 0.0), 4.9))
    s = pr.record_command(s, pr.Command(1.0, (0.5, 0.0, 0.0), 4.9))
    assert pr.advance(p, s, 1.05).omega_act_rad_s == (0.0, 0.0, 0.0)
    assert pr.advance(p, s, 1.2).omega_act_rad_s == (0.5, 0.0, 0.0)


@pytest.mark.parametrize("delay_s,tau_s", [(0.0, 0.02), (0.05, 0.02), (0.1, 0.08), (0.05, 0.0)])
def test_prediction_matches_the_plant_it_models(delay_s: float, tau_s: float) -> None:
    """Random held commands through delay + lag: the prediction over D equals the plant's
    state D later to integration accuracy (no disturbance, exact mass; fine sub-steps: the
    error shrinks with them, 2 mm over 100 ms at the default 5 ms)."""
    rng = np.random.default_rng(3)
    dt = 0.001
    p = _params(delay_s, tau_s, substep_s=0.0005)
    plant = dynamics.PlantParams(mass_kg=MASS, disturbance=False)
    x = dynamics.initial_state((0.0, 0.0, -5.0))
    s = pr.initial_state()
    om = (0.0, 0.0, 0.0)
    queue: list[tuple[float, tuple[float, float, float], float]] = []
    cmd = ((0.0, 0.0, 0.0), MASS * 9.81)
    preds: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}
    states: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}
    n = 1500
    for k in range(n):
        t = k * dt
        s = pr.advance(p, s, t)
        if k % 10 == 0:
            pos, vel, _ = pr.predict(p, s, x.p_ned_m, x.v_ned_m_s, x.r_body_to_ned, (0.0, 0.0, 0.0))
            preds[k + int(round(delay_s / dt))] = (pos, vel)
        states[k] = (x.p_ned_m, x.v_ned_m_s)
        if k % 37 == 0:  # a new event-triggered command now and then
            cmd = (tuple(float(c) for c in rng.uniform(-1.0, 1.0, 3)),
                   MASS * 9.81 * float(rng.uniform(0.8, 1.2)))
            s = pr.record_command(s, pr.Command(t, cmd[0], cmd[1]))
        queue.append((t, cmd[0], cmd[1]))
        # the vehicle: the command of delay_s ago, through the lag
        applied = ((0.0, 0.0, 0.0), 0.0)
        for tq, w, thr in queue:
            if tq <= t - delay_s + 1e-9:
                applied = (w, thr)
        c = 1.0 if tau_s == 0.0 else 1.0 - math.exp(-dt / tau_s)
        om = tuple(om[i] + c * (applied[0][i] - om[i]) for i in range(3))
        x = dynamics.step(plant, x, applied[1], om, dt, rng)
    worst_p = max(max(abs(a - b) for a, b in zip(preds[k][0], states[k][0]))
                  for k in preds if 200 <= k < n)
    worst_v = max(max(abs(a - b) for a, b in zip(preds[k][1], states[k][1]))
                  for k in preds if 200 <= k < n)
    assert worst_p < 3e-4, (worst_p, worst_v)
    assert worst_v < 3e-3, (worst_p, worst_v)


def test_predicted_measurement_feeds_the_observer_the_measured_state() -> None:
    p = _params(0.05, 0.02)
    s = pr.record_command(pr.initial_state(), pr.Command(0.0, (0.0, 0.3, 0.0), 6.0))
    s = pr.advance(p, s, 0.5)
    m = Measurement((0.0, 0.0, -2.0), (1.0, 0.0, 0.0), dynamics.IDENTITY, (0.0, 0.0, -2.0),
                    (1.0, 0.0, 0.0))
    out = pr.predicted_measurement(p, s, m, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert out.v_do_ned_m_s == m.v_ned_m_s
    assert out.force_do_n == pytest.approx((0.0, 0.0, -6.0))
    assert out.p_ref_ned_m == pytest.approx((0.05, 0.0, -2.0))
    assert out.p_ned_m[0] > 0.049  # moved on with its velocity


def _rot_x(angle_rad: float) -> tuple[float, ...]:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return (1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)


def test_an_older_attitude_is_carried_to_the_position_sample_on_the_rates() -> None:
    """Issue 13: ATTITUDE_QUATERNION and LOCAL_POSITION_NED are two streams at their own phases
    (31 ms apart in a virtual-time demo at 14 Hz).  Rolling at 2 rad/s, an attitude 31 ms old
    is 0.062 rad behind: carried on the rates it reaches the roll of the position's instant."""
    p = _params(0.05, 0.02)
    roll_rate = 2.0
    s = pr.record_command(pr.initial_state(), pr.Command(0.0, (roll_rate, 0.0, 0.0), MASS * 9.81))
    s = pr.advance(p, s, 1.0)  # the modelled roll rate has long reached 2 rad/s
    t_att, t_pos = 1.2, 1.231
    sample = pr.Sample((0.0, 0.0, -2.0), (0.0, 0.0, 0.0), _rot_x(0.3), t_pos,
                       (roll_rate, 0.0, 0.0), t_att)
    carried = pr.attitude_at_sample(p, s, sample)
    assert carried.r_t_s is None
    assert carried.r_body_to_ned == pytest.approx(_rot_x(0.3 + roll_rate * 0.031), abs=1e-9)
    assert carried.p_ned_m == sample.p_ned_m and carried.t_s == t_pos
    # the measured rates start the carry: a vehicle not yet rolling (its command still on its
    # way) is carried less far than the model's rates alone would carry it
    slow = pr.attitude_at_sample(p, s, sample._replace(omega_frd_rad_s=(0.0, 0.0, 0.0)))
    assert 0.3 < math.asin(slow.r_body_to_ned[7]) < 0.3 + roll_rate * 0.031 - 0.01
    # same stamp, or no stamp: nothing to carry
    same = sample._replace(r_t_s=t_pos)
    assert pr.attitude_at_sample(p, s, same).r_body_to_ned == same.r_body_to_ned
    plain = pr.Sample(sample.p_ned_m, sample.v_ned_m_s, sample.r_body_to_ned, t_pos)
    assert pr.attitude_at_sample(p, s, plain) == plain


def test_bridging_from_a_split_sample_predicts_what_a_whole_one_does() -> None:
    """bridged_measurement carries the attitude once per sample: every bridge step from the
    split sample predicts the state a sample measured whole at the position's instant gives."""
    p = _params(0.05, 0.0)
    s0 = pr.record_command(pr.initial_state(), pr.Command(0.0, (1.5, 0.0, 0.0), MASS * 9.81))
    ref = Measurement((0.0, 0.0, -2.0), (0.0, 0.0, 0.0), dynamics.IDENTITY, (0.0, 0.0, -2.0), None)
    t_att, t_pos = 2.0, 2.03
    split = pr.Sample((0.0, 0.0, -2.0), (0.0, 0.0, 0.0), _rot_x(0.1), t_pos, (1.5, 0.0, 0.0),
                      t_att)
    whole = pr.Sample((0.0, 0.0, -2.0), (0.0, 0.0, 0.0), _rot_x(0.1 + 1.5 * 0.03), t_pos)
    b_split, s_split = pr.BridgeState(), pr.advance(p, s0, 1.9)
    b_whole, s_whole = pr.BridgeState(), pr.advance(p, s0, 1.9)
    for t_now in (2.04, 2.05, 2.06):
        m_split, b_split, s_split = pr.bridged_measurement(
            p, b_split, s_split, split, ref, (0.0, 0.0, 0.0), t_now, (0.0, 0.0, 0.0), 0.0)
        m_whole, b_whole, s_whole = pr.bridged_measurement(
            p, b_whole, s_whole, whole, ref, (0.0, 0.0, 0.0), t_now, (0.0, 0.0, 0.0), 0.0)
        assert m_split.r_body_to_ned == pytest.approx(m_whole.r_body_to_ned, abs=1e-9)
        assert m_split.v_ned_m_s == pytest.approx(m_whole.v_ned_m_s, abs=1e-9)
