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
