"""The paper's Section V, reproduced in process (the acceptance figures of the core)."""

import functools

import numpy as np
import pytest

from companion.config import load_config, replace_section
from companion.sim.metrics import summarize
from companion.sim.runner import run


@functools.lru_cache(maxsize=None)
def _run(case, transmit="event", thrust="hold", seed=0, theta=None):
    cfg = load_config(f"configs/paper_case{case}.toml")
    cfg = replace_section(cfg, "trigger", transmit=transmit, thrust=thrust, periodic_hz=1000.0)
    if theta is not None:
        cfg = replace_section(cfg, "trigger", theta=theta, thrust_deviation_n=0.0)
    res = run(cfg, seed=seed)
    return res, summarize(res, 5.0)


@pytest.mark.parametrize("case", [1, 2])
def test_case_converges_and_sends_far_fewer_setpoints_than_control_steps(case):
    res, s = _run(case)
    assert not s["diverged"]
    e = np.linalg.norm(res.e_p_m, axis=1)
    assert e[0] > 0.15  # starts off the reference: p(0) = (0, 0.8, 2) vs p_d(0) = (0, 1, 2)
    assert s["rmse_ep_m"] < 0.05 and s["max_ep_m"] < 0.1
    assert s["setpoints_sent"] < 0.05 * s["control_steps"]


@pytest.mark.parametrize("case", [1, 2])
def test_event_with_held_thrust_is_within_1_3x_of_1khz_streaming_at_5_percent_of_its_setpoints(case):
    _, ev = _run(case)
    _, per = _run(case, transmit="periodic")
    assert per["setpoints_sent"] == per["control_steps"]
    assert ev["rmse_ep_m"] <= 1.3 * per["rmse_ep_m"]
    assert ev["setpoints_sent"] <= 0.05 * per["setpoints_sent"]


@pytest.mark.parametrize("case", [1, 2])
def test_events_are_frequent_at_first_and_sparse_later(case):
    res, _ = _run(case)
    first = np.count_nonzero(res.tx_t_s < 1.0)
    later = np.count_nonzero((res.tx_t_s >= 10.0) & (res.tx_t_s < 11.0))
    assert first > 3 * max(later, 1)


@pytest.mark.parametrize("case", [1, 2])
@pytest.mark.parametrize("thrust", ["hold", "continuous"])
def test_thrust_stays_positive_and_the_thrust_axis_follows_r3d(case, thrust):
    """A sign error in (37) can track position upside down with negative thrust."""
    res, s = _run(case, thrust=thrust)
    assert np.min(res.thrust_n) > 0.5  # hover is 5.2 N
    assert np.min(res.r3_dot_r3d[res.t_s >= 1.0]) > 0.95
    # body z (down) points down: the vehicle is upright
    assert not s["diverged"]


def test_theta_zero_fires_exactly_at_the_fixed_threshold():
    """With theta = 0, every trigger event has ||b|| >= 1/sqrt(y) and no step in between does."""
    res, s = _run(2, theta=(0.0, 0.0, 0.0))
    cfg = load_config("configs/paper_case2.toml")
    y = cfg.trigger.y
    b_sq = res.trigger_value / y  # value = b^T b y when theta = 0
    tx_steps = set(np.round(res.tx_t_s / res.dt_s).astype(int).tolist())
    fired = b_sq >= 1.0 / y
    for k in np.nonzero(fired)[0]:
        assert k in tx_steps
    assert s["sent_by_cause"].get("trigger", 0) == int(np.count_nonzero(fired[1:]))  # 0: initial


def test_one_seed_gives_identical_runs_and_another_seed_differs():
    cfg = load_config("configs/paper_case2.toml")
    a = run(cfg, seed=7, duration_s=3.0)
    b = run(cfg, seed=7, duration_s=3.0)
    c = run(cfg, seed=8, duration_s=3.0)
    np.testing.assert_array_equal(a.p_ned_m, b.p_ned_m)
    np.testing.assert_array_equal(a.tx_t_s, b.tx_t_s)
    assert not np.array_equal(a.p_ned_m, c.p_ned_m)


def test_disturbance_estimate_follows_the_compound_disturbance():
    res, _ = _run(2)
    late = res.t_s >= 5.0
    err = np.linalg.norm(res.d_hat_n[late] - res.d_true_n[late], axis=1)
    spread = np.linalg.norm(res.d_true_n[late] - res.d_true_n[late].mean(axis=0), axis=1)
    assert np.sqrt(np.mean(err ** 2)) < 0.3 * np.sqrt(np.mean(spread ** 2)) + 0.02


def test_uplink_delay_reaches_the_vehicle_later_and_zero_delay_changes_nothing():
    cfg = load_config("configs/paper_case2.toml")
    base = run(cfg, seed=2, duration_s=2.0)
    zero = run(cfg, seed=2, duration_s=2.0, uplink_delay_s=0.0)
    late = run(cfg, seed=2, duration_s=2.0, uplink_delay_s=0.02)
    np.testing.assert_array_equal(base.p_ned_m, zero.p_ned_m)
    # for the first 20 ms the vehicle still flies the first command: same start, then it differs
    np.testing.assert_array_equal(late.p_ned_m[:2], base.p_ned_m[:2])
    assert not np.array_equal(late.p_ned_m, base.p_ned_m)
    assert not late.diverged
