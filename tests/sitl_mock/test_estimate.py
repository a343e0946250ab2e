"""The telemetry's estimate model: exact by default; seeded noise, smooth drift and delay."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sitl_mock.autopilot import Autopilot
from sitl_mock.config import EstimateConfig, default_config, load_config
from sitl_mock.dynamics import IDENTITY
from sitl_mock.estimate import EstimateModel, small_rotation

from .helpers import Client
from .test_config import MOCK_TOML

PX4SIH_TOML = MOCK_TOML.parent / "mock_px4sih.toml"
ZERO = (0.0, 0.0, 0.0)


def sample(cfg: EstimateConfig, n: int, dt_s: float, seed: int = 0, on_ground: bool = False,
           p=ZERO, v=ZERO, omega=ZERO) -> np.ndarray:
    """n estimates of a vehicle at rest at the origin, dt_s apart: rows p (3), v (3), omega (3)."""
    m = EstimateModel(cfg, np.random.default_rng(seed))
    out = np.empty((n, 9))
    for k in range(n):
        e = m.estimate(k * dt_s, p, v, IDENTITY, omega, on_ground)
        out[k] = (*e.p_ned_m, *e.v_ned_m_s, *e.omega_frd_rad_s)
    return out


def test_default_estimate_is_the_truth_itself() -> None:
    m = EstimateModel(EstimateConfig(), np.random.default_rng(0))
    p, v, r, w = (1.0, 2.0, -3.0), (0.1, 0.2, 0.3), IDENTITY, (0.01, 0.02, 0.03)
    e = m.estimate(1.0, p, v, r, w)
    assert e.p_ned_m is p and e.v_ned_m_s is v and e.r_body_to_ned is r and e.omega_frd_rad_s is w


@pytest.mark.parametrize(("field", "cols", "std"), [
    ("position_noise_m", slice(0, 3), 0.01),
    ("velocity_noise_m_s", slice(3, 6), 0.02),
    ("rate_noise_rad_s", slice(6, 9), 0.005),
])
def test_white_noise_has_the_configured_std_and_zero_mean(field: str, cols: slice,
                                                          std: float) -> None:
    x = sample(dataclasses.replace(EstimateConfig(), **{field: std}), 20000, 0.01)[:, cols]
    assert x.std(axis=0) == pytest.approx([std] * 3, rel=0.03)
    assert np.all(np.abs(x.mean(axis=0)) < 4 * std / math.sqrt(len(x)))
    lag1 = np.corrcoef(x[1:, 0], x[:-1, 0])[0, 1]
    assert abs(lag1) < 0.03  # white: one sample says nothing about the next


def test_noise_is_reproducible_with_the_seed_and_differs_without() -> None:
    cfg = EstimateConfig(position_noise_m=0.01, velocity_drift_xy_m_s=0.1)
    a, b, c = sample(cfg, 500, 0.01, 7), sample(cfg, 500, 0.01, 7), sample(cfg, 500, 0.01, 8)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_one_instant_one_estimate() -> None:
    """Every message sent at one simulated instant carries the same estimate."""
    m = EstimateModel(EstimateConfig(position_noise_m=0.01), np.random.default_rng(0))
    a = m.estimate(2.0, ZERO, ZERO, IDENTITY, ZERO)
    assert m.estimate(2.0, ZERO, ZERO, IDENTITY, ZERO) == a
    assert m.estimate(2.001, ZERO, ZERO, IDENTITY, ZERO) != a


def test_drift_is_smooth_with_the_configured_std_and_correlation_time() -> None:
    tau, sigma, dt = 1.0, 0.2, 0.02
    cfg = EstimateConfig(velocity_drift_xy_m_s=sigma, velocity_drift_tau_s=tau)
    x = sample(cfg, 100_000, dt, 3)[:, 3]
    assert x.std() == pytest.approx(sigma, rel=0.1)
    assert np.diff(x).std() < 0.02 * sigma  # smooth: no white part
    e = x - x.mean()
    f = np.fft.rfft(e, 2 * len(e))
    acf = np.fft.irfft(f * np.conj(f))[: len(e)]
    acf /= acf[0]
    # two first-order stages of time constant tau: acf(t) = (1 + t/tau) exp(-t/tau)
    assert acf[round(tau / dt)] == pytest.approx(2 * math.exp(-1), abs=0.1)


def test_drift_is_smaller_on_the_ground() -> None:
    cfg = EstimateConfig(position_drift_xy_m=0.2, position_drift_tau_s=0.5,
                         ground_drift_scale=0.05)
    x = sample(cfg, 40_000, 0.02, 4, on_ground=True)[:, 0]
    assert x.std() == pytest.approx(0.01, rel=0.15)


@pytest.mark.parametrize("field", ["position_delay_s", "velocity_delay_s", "attitude_delay_s"])
def test_delayed_estimate_reports_the_truth_of_delay_ago(field: str) -> None:
    m = EstimateModel(dataclasses.replace(EstimateConfig(), **{field: 0.03}),
                      np.random.default_rng(0))
    for k in range(200):  # the truth: p = v = omega = t (1 kHz physics)
        t = k * 0.001
        m.record(t, (t, 0.0, 0.0), (t, 0.0, 0.0), IDENTITY, (t, 0.0, 0.0))
    t = 0.199
    e = m.estimate(t, (t, 0.0, 0.0), (t, 0.0, 0.0), IDENTITY, (t, 0.0, 0.0))
    got = {"position_delay_s": e.p_ned_m[0], "velocity_delay_s": e.v_ned_m_s[0],
           "attitude_delay_s": e.omega_frd_rad_s[0]}
    for name, value in got.items():
        assert value == pytest.approx(t - 0.03 if name == field else t, abs=1e-12)


def test_attitude_error_is_a_small_proper_rotation() -> None:
    r = small_rotation(IDENTITY, 0.02, -0.01, 0.03)
    m = np.array(r).reshape(3, 3)
    assert m @ m.T == pytest.approx(np.eye(3), abs=1e-12) and np.linalg.det(m) == pytest.approx(1)
    angle = math.acos((np.trace(m) - 1) / 2)
    assert angle == pytest.approx(math.sqrt(0.02**2 + 0.01**2 + 0.03**2), rel=0.01)


def test_attitude_drift_tilts_the_reported_attitude() -> None:
    m = EstimateModel(EstimateConfig(attitude_drift_rad=0.03, attitude_drift_tau_s=0.5),
                      np.random.default_rng(5))
    angles = []
    for k in range(20_000):
        r = m.estimate(k * 0.02, ZERO, ZERO, IDENTITY, ZERO).r_body_to_ned
        angles.append(math.acos(max(-1.0, min(1.0, (r[0] + r[4] + r[8] - 1) / 2))))
    # three independent axes of std 0.03: rms angle 0.03 sqrt(3)
    assert math.sqrt(np.mean(np.square(angles))) == pytest.approx(0.03 * math.sqrt(3), rel=0.15)


# ------------------------------------------------------------------ in the autopilot
def _climb(ap: Autopilot) -> Client:
    cl = Client(ap)
    cl.run(0.3, thrust=0.5)
    cl.ack(400, 1)
    cl.ack(176, 1, 6, 0)
    cl.run(3.0, thrust=0.6)
    return cl


def test_the_px4sih_mock_reports_an_estimate_and_records_the_truth() -> None:
    ap = Autopilot(load_config(PX4SIH_TOML))
    cl = _climb(ap)
    lpn = cl.last("LOCAL_POSITION_NED")
    truth = ap.truth_to_write()[-1]
    assert not ap.vehicle.on_ground
    assert truth["p_ned_m"] == list(ap.vehicle.plant.p_ned_m)  # the truth file stays exact
    reported = (lpn.x, lpn.y, lpn.z)
    assert math.dist(reported, ap.vehicle.plant.p_ned_m) > 1e-3  # the wire carries the estimate
    assert math.dist(reported, ap.vehicle.plant.p_ned_m) < 2.0


def test_the_default_mock_reports_the_exact_state() -> None:
    ap = Autopilot(dataclasses.replace(default_config(), plant=dataclasses.replace(
        default_config().plant, disturbance=False)))
    cl = _climb(ap)
    lpn = cl.last("LOCAL_POSITION_NED")
    assert (lpn.x, lpn.y, lpn.z) == pytest.approx(ap.vehicle.plant.p_ned_m, abs=1e-5)


def test_sampled_estimate_is_the_last_sample_and_carries_its_time() -> None:
    m = EstimateModel(EstimateConfig(sample_period_s=0.004), np.random.default_rng(0))
    for k in range(11):  # the truth up to now, 0.010 s
        t = k * 0.001
        m.record(t, (t, 0.0, 0.0), ZERO, IDENTITY, ZERO)
    e = m.estimate(0.0105, (0.0105, 0.0, 0.0), ZERO, IDENTITY, ZERO)
    assert e.t_s == pytest.approx(0.008) and e.p_ned_m[0] == pytest.approx(0.008)


def test_px4sih_streams_come_on_the_estimators_250_hz_grid() -> None:
    ap = Autopilot(load_config(PX4SIH_TOML))
    cl = Client(ap)
    assert cl.ack(511, 32, 10_000) == 0  # LOCAL_POSITION_NED at 100 Hz, as the companion asks
    cl.run(2.0)
    stamps = [m.time_boot_ms for m in cl.inbox if m.get_type() == "LOCAL_POSITION_NED"][10:]
    assert all(t % 4 == 0 for t in stamps)
    gaps = set(np.diff(stamps).tolist())
    assert gaps <= {8, 12} and np.mean(np.diff(stamps)) == pytest.approx(10.0, abs=0.1)
