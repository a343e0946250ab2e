"""The pure fits of companion identify on synthetic data with known delay and lag."""

from __future__ import annotations

import numpy as np
import pytest

from companion.identify.fit import (
    Grid,
    IdentificationError,
    autopilot_time,
    fit_delay_lag,
    hold_on_grid,
    smooth,
    smoothed_derivative,
)
from tests.identify.synth import doublet_command, respond

STARTS = (1.0, 3.0, 5.0, 7.0, 9.0, 11.0)  # s, doublet starts


def flight(delay_s: float, tau_s: float, noise: float = 0.0, seed: int = 0,
           half_s: float = 0.15, amplitude: float = 0.5, gain: float = 1.0,
           ) -> tuple[Grid, np.ndarray, np.ndarray, np.ndarray]:
    """Commands at 100 Hz (with 1-3 ms jitter), samples at ms-stamped ~100 Hz; returns the
    grid, the held command on it, the sample times and the measured values."""
    rng = np.random.default_rng(seed)
    t_cmd = np.cumsum(np.full(1400, 0.01)) + rng.uniform(0.001, 0.003, 1400)
    u = doublet_command(t_cmd, STARTS, half_s, amplitude) + 0.02 * np.sin(3.0 * t_cmd)
    t_meas = np.round(np.arange(0.5, 13.5, 0.01) + rng.uniform(0, 0.004, 1300), 3)
    t_meas.sort()
    y = respond(t_cmd, u, t_meas, delay_s, tau_s, gain) + noise * rng.standard_normal(t_meas.size)
    grid = Grid.covering(t_cmd[0] - 0.5, t_meas[-1] + 0.01)
    return grid, hold_on_grid(grid, t_cmd, u), t_meas, y


# ---------------------------------------------------------------- clock
def test_autopilot_time_is_the_newest_sample_received() -> None:
    wall = np.arange(0.0, 2.0, 0.0025)  # a sample every 2.5 ms of wall time ...
    boot = 4.0 * wall + 10.0  # ... of an autopilot running 4x faster
    q = np.array([1.0011, 1.5, 1.9999])
    t = autopilot_time(q, wall, boot)
    assert t == pytest.approx(boot[np.searchsorted(wall, q, side="right") - 1])
    assert np.all(t <= 4.0 * q + 10.0) and np.all(4.0 * q + 10.0 - t < 4.0 * 0.0025 + 1e-9)


def test_autopilot_time_is_not_pulled_back_by_a_stale_sample() -> None:
    wall = np.array([0.0, 0.01, 0.02, 0.021, 0.03])
    boot = np.array([5.0, 5.01, 5.02, 4.5, 5.03])  # the fourth arrived half a second late
    assert autopilot_time(np.array([0.0215]), wall, boot)[0] == pytest.approx(5.02)


def test_autopilot_time_is_nan_before_any_sample_and_after_silence() -> None:
    wall = np.array([1.0, 1.01])
    t = autopilot_time(np.array([0.5, 1.005, 3.0]), wall, np.array([7.0, 7.01]))
    assert np.isnan(t[0]) and np.isfinite(t[1]) and np.isnan(t[2])


# ---------------------------------------------------------------- delay and lag
@pytest.mark.parametrize(("delay_s", "tau_s"), [(0.0, 0.02), (0.04, 0.06), (0.048, 0.08),
                                                (0.1, 0.15), (0.02, 0.0)])
def test_known_delay_and_lag_are_recovered(delay_s: float, tau_s: float) -> None:
    grid, u, t, y = flight(delay_s, tau_s)
    f = fit_delay_lag("roll", grid, u, t, y)
    assert f.delay_s == pytest.approx(delay_s, abs=0.0015)
    assert f.tau_s == pytest.approx(tau_s, rel=0.05, abs=0.0015)
    assert f.gain == pytest.approx(1.0, abs=0.02) and f.r2 > 0.995
    assert not f.at_bound and f.excluded_fraction == 0.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_noisy_response_is_recovered_within_ten_percent(seed: int) -> None:
    grid, u, t, y = flight(0.048, 0.08, noise=0.05, seed=seed)  # 10 % of the doublet
    f = fit_delay_lag("pitch", grid, u, t, y, min_input_std=0.03)
    assert f.delay_s == pytest.approx(0.048, rel=0.1)
    assert f.tau_s == pytest.approx(0.08, rel=0.1)
    assert 0.8 < f.r2 < 0.999  # the noise shows in the quality


def test_gain_and_offset_are_fitted() -> None:
    grid, u, t, y = flight(0.03, 0.05, gain=0.8)
    f = fit_delay_lag("yaw", grid, u, t, y + 0.1)
    assert f.gain == pytest.approx(0.8, rel=0.01) and f.offset == pytest.approx(0.1, abs=0.005)


def test_no_excitation_is_an_error_not_a_number() -> None:
    grid, _, t, _ = flight(0.04, 0.06)
    u = np.full(grid.n, 0.01)
    with pytest.raises(IdentificationError, match="no excitation"):
        fit_delay_lag("roll", grid, u, t, np.zeros_like(t) + 0.01, min_input_std=0.03)


def test_too_few_samples_is_an_error() -> None:
    grid, u, t, y = flight(0.04, 0.06)
    with pytest.raises(IdentificationError, match="usable samples"):
        fit_delay_lag("roll", grid, u, t[:50], y[:50])


def test_a_stretch_where_the_loop_stalled_is_left_out() -> None:
    """In one doublet the vehicle answered 120 ms later than elsewhere (a host stall holding
    commands back): the screening drops that stretch and the estimate stays."""
    grid, u, t, y = flight(0.04, 0.06)
    rng = np.random.default_rng(0)
    t_cmd = np.arange(0.0, 14.0, 0.01)
    late = respond(t_cmd, doublet_command(t_cmd, STARTS, 0.15, 0.5) + 0.02 * np.sin(3 * t_cmd),
                   t, 0.16, 0.06)
    stall = (t > 4.9) & (t < 6.1)
    y = np.where(stall, late, y) + 0.002 * rng.standard_normal(t.size)
    unscreened = fit_delay_lag("roll", grid, u, t, y, segment_s=0.0)
    f = fit_delay_lag("roll", grid, u, t, y)
    assert f.excluded_fraction > 0.05 and f.segments_used < f.segments_excited
    assert f.delay_s == pytest.approx(0.04, rel=0.1) and f.tau_s == pytest.approx(0.06, rel=0.1)
    assert abs(unscreened.delay_s - 0.04) + abs(unscreened.tau_s - 0.06) > \
        abs(f.delay_s - 0.04) + abs(f.tau_s - 0.06)


# ---------------------------------------------------------------- thrust: a derivative
def test_smooth_keeps_constants_and_is_zero_phase() -> None:
    x = np.zeros(2001)
    x[1000] = 1.0
    y = smooth(x, 41)
    k = np.arange(x.size)
    assert float(np.sum(k * y) / np.sum(y)) == pytest.approx(1000.0, abs=1e-6)
    assert smooth(np.full(50, 3.0), 9) == pytest.approx(np.full(50, 3.0))


def test_acceleration_fit_through_a_smoothed_derivative() -> None:
    """Velocity samples of a_up = k cos(tilt) lag(u)(t - D) + c: the fit on the smoothed
    derivative, its model smoothed alike, gives k, c (so the hover thrust -c / k), D, tau."""
    k_true, c_true, d_true, tau_true = 20.0, -9.81, 0.02, 0.05
    rng = np.random.default_rng(4)
    t_cmd = np.arange(0.0, 14.0, 0.01) + 0.002
    u = 0.49 + doublet_command(t_cmd, STARTS, 0.25, 0.05)
    t_fine = np.arange(0.5, 13.5, 0.001)
    cos_tilt = 1.0 - 0.01 * (1 + np.sin(0.7 * t_fine))
    a_up = k_true * cos_tilt * respond(t_cmd, u, t_fine, d_true, tau_true) + c_true
    v_up = np.concatenate([[0.0], np.cumsum((a_up[1:] + a_up[:-1]) / 2 * 0.001)])
    t_meas = t_fine[::10]
    v_meas = v_up[::10] + 0.001 * rng.standard_normal(t_meas.size)
    grid = Grid.covering(t_cmd[0] - 0.5, t_meas[-1] + 0.01)
    width = 80  # 40 ms at 0.5 ms
    acc = smoothed_derivative(grid, t_meas, v_meas, width)
    idx = np.round(grid.index(t_meas)).astype(int)
    inner = (t_meas > 1.0) & (t_meas < 13.0)
    f = fit_delay_lag("thrust", grid, hold_on_grid(grid, t_cmd, u), t_meas[inner],
                      acc[idx][inner], multiplier=cos_tilt[::10][inner],
                      post=lambda x: smooth(x, width))
    assert f.gain == pytest.approx(k_true, rel=0.02)
    assert -f.offset / f.gain == pytest.approx(-c_true / k_true, rel=0.01)
    assert f.delay_s == pytest.approx(d_true, abs=0.004)
    assert f.tau_s == pytest.approx(tau_true, rel=0.15)
