"""What the telemetry reports instead of the truth: an estimator's error model (PX4's EKF2).

PX4 does not stream the vehicle's state but its estimate of it, and that estimate is late, noisy
and drifts (measured on PX4 SITL + SIH: EKF2's position and velocity errors are slowly varying,
decimetres and decimetres per second in flight, with millimetres of white noise; attitude errors
of a few hundredths of a radian; body rates with gyro noise).  The model, per axis:

    x_reported(t) = x_true(t - delay) + drift(t) + white(t)

* ``drift``: smooth, as EKF2's errors are (their sample-to-sample change is millimetres): a
  first-order Gauss-Markov process ``u`` (time constant ``tau``: ``position_drift_tau_s``,
  ``velocity_drift_tau_s`` or ``attitude_drift_tau_s``, advanced exactly over any
  interval h: ``u <- u e^{-h/tau} + sqrt(2) sigma sqrt(1 - e^{-2h/tau}) N(0, 1)``) through a
  first-order low-pass of the same ``tau`` (``drift <- drift + (1 - e^{-h/tau}) (u - drift)``),
  whose stationary std is ``sigma``; on the ground
  ``sigma`` is ``ground_drift_scale`` times the in-flight one (EKF2's errors grow in flight:
  measured 20 times smaller standing than flying), so it grows over ~tau after take-off;
* ``white``: zero-mean Gaussian, std from the config, drawn once per reported instant;
* attitude: a small rotation ``R_rep = R_true(t - delay) exp(S(drift + white))`` in body axes;
  body rates get their own white noise, with the attitude's delay, and in flight a fast
  Gauss-Markov error per axis (``flight_rate_noise_*``: PX4 + SIH report 0.07 / 0.04 / 0.016
  rad/s of 10-60 Hz content on roll / pitch / yaw rate in flight that the true rates lack).

The estimator runs every ``sample_period_s`` (PX4: 250 Hz): a message carries the estimate of the
last multiple of it, stamped with that time (so a 100 Hz stream comes 8 or 12 ms apart, as
PX4's do); 0 means every physics step.  One estimate per sample (every message of that sample
carries the same one).
With every std and delay 0 the truth objects come back unchanged, so the default mock still
reports the exact state.  Sans-I/O and clock-free: time is passed in; the generator is
injected.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

from sitl_mock.config import EstimateConfig
from sitl_mock.dynamics import Mat3, Vec3, orthonormalize

HISTORY_MARGIN_S = 0.005  # extra truth history kept beyond the longest delay, s


class Estimate(NamedTuple):
    """The state as the telemetry reports it (NED, FRD; SI units)."""

    t_s: float  # the estimator's sample time: the messages' time_boot_ms
    p_ned_m: Vec3
    v_ned_m_s: Vec3
    r_body_to_ned: Mat3  # row-major rotation matrix
    omega_frd_rad_s: Vec3


def _is_zero(cfg: EstimateConfig) -> bool:
    return all(getattr(cfg, name) == 0.0 for name in (
        "position_noise_m", "velocity_noise_m_s", "attitude_noise_rad", "rate_noise_rad_s",
        "flight_rate_noise_roll_rad_s", "flight_rate_noise_pitch_rad_s",
        "flight_rate_noise_yaw_rad_s",
        "position_drift_xy_m", "position_drift_z_m", "velocity_drift_xy_m_s",
        "velocity_drift_z_m_s", "attitude_drift_rad", "position_delay_s", "velocity_delay_s",
        "attitude_delay_s", "sample_period_s"))


def small_rotation(r: Mat3, ax: float, ay: float, az: float) -> Mat3:
    """``R exp(S(a))`` for a small body-axis rotation ``a`` (rad), to first order."""
    e = (1.0, -az, ay, az, 1.0, -ax, -ay, ax, 1.0)
    m = tuple(sum(r[3 * i + k] * e[3 * k + j] for k in range(3))
              for i in range(3) for j in range(3))
    return orthonormalize(m)  # type: ignore[arg-type]


class EstimateModel:
    """Turns the truth into the reported estimate. Mutable (drift state, truth history)."""

    def __init__(self, cfg: EstimateConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.exact = _is_zero(cfg)
        self.max_delay_s = max(cfg.position_delay_s, cfg.velocity_delay_s, cfg.attitude_delay_s)
        self.history_s = self.max_delay_s + cfg.sample_period_s  # truth kept this far back, s
        self._history: deque[tuple[float, Vec3, Vec3, Mat3, Vec3]] = deque()
        self._drift = np.zeros(9)  # p (3), v (3), attitude (3): the smoothed error
        self._drift_u = np.zeros(9)  # the Gauss-Markov process it follows
        self._drift_sigma = np.array(
            [cfg.position_drift_xy_m] * 2 + [cfg.position_drift_z_m]
            + [cfg.velocity_drift_xy_m_s] * 2 + [cfg.velocity_drift_z_m_s]
            + [cfg.attitude_drift_rad] * 3)
        self._white_sigma = np.array(
            [cfg.position_noise_m] * 3 + [cfg.velocity_noise_m_s] * 3
            + [cfg.attitude_noise_rad] * 3 + [cfg.rate_noise_rad_s] * 3)
        self._rate_sigma = np.array([cfg.flight_rate_noise_roll_rad_s,
                                     cfg.flight_rate_noise_pitch_rad_s,
                                     cfg.flight_rate_noise_yaw_rad_s])
        self._rate_err = np.zeros(3)  # the in-flight rate error (Gauss-Markov), rad/s
        self._drift_tau_s = np.array([cfg.position_drift_tau_s] * 3 + [cfg.velocity_drift_tau_s] * 3
                                     + [cfg.attitude_drift_tau_s] * 3)
        self._drifting = bool(np.any(self._drift_sigma > 0.0) or np.any(self._rate_sigma > 0.0))
        self._noisy = bool(np.any(self._white_sigma > 0.0))
        self._t_drift_s: float | None = None
        self._cache: tuple[float, Estimate] | None = None

    def record(self, t_s: float, p: Vec3, v: Vec3, r: Mat3, omega: Vec3) -> None:
        """Remember the truth at ``t_s`` (every physics step; kept for the delays and sampling)."""
        if self.history_s <= 0.0:
            return
        h = self._history
        h.append((t_s, p, v, r, omega))
        horizon = t_s - self.history_s - HISTORY_MARGIN_S
        while len(h) > 1 and h[1][0] <= horizon:
            h.popleft()

    def _truth_at(self, t_s: float) -> tuple[float, Vec3, Vec3, Mat3, Vec3] | None:
        """The last recorded truth at or before ``t_s`` (the oldest one if none is)."""
        best = None
        for rec in reversed(self._history):
            best = rec
            if rec[0] <= t_s + 1e-9:
                break
        return best

    def _advance_drift(self, t_s: float, on_ground: bool) -> None:
        if not self._drifting:
            return
        sigma = self._drift_sigma * (self.cfg.ground_drift_scale if on_ground else 1.0)
        rate_sigma = 0.0 * self._rate_sigma if on_ground else self._rate_sigma
        if self._t_drift_s is None:  # start near the stationary distribution
            self._drift = sigma * self.rng.standard_normal(9)
            self._drift_u = self._drift.copy()
            self._rate_err = rate_sigma * self.rng.standard_normal(3)
        else:
            h = t_s - self._t_drift_s
            if h > 0.0:
                kv = np.exp(-h / self._drift_tau_s)
                self._drift_u = self._drift_u * kv + math.sqrt(2.0) * sigma * np.sqrt(
                    1.0 - kv * kv) * self.rng.standard_normal(9)
                self._drift = self._drift + (1.0 - kv) * (self._drift_u - self._drift)
                k = math.exp(-h / self.cfg.flight_rate_noise_tau_s)
                self._rate_err = self._rate_err * k + rate_sigma * math.sqrt(1.0 - k * k) * (
                    self.rng.standard_normal(3))
        self._t_drift_s = t_s

    def estimate(self, t_s: float, p: Vec3, v: Vec3, r: Mat3, omega: Vec3,
                 on_ground: bool = False) -> Estimate:
        """The reported state at ``t_s`` given the truth now (``p``, ``v``, ``r``, ``omega``)."""
        if self.exact:
            return Estimate(t_s, p, v, r, omega)
        cfg = self.cfg
        if cfg.sample_period_s > 0.0:
            t_s = math.floor(t_s / cfg.sample_period_s + 1e-6) * cfg.sample_period_s
        if self._cache is not None and self._cache[0] == t_s:
            return self._cache[1]
        if self.history_s > 0.0:
            now = (t_s, p, v, r, omega)
            p = (self._truth_at(t_s - cfg.position_delay_s) or now)[1]
            v = (self._truth_at(t_s - cfg.velocity_delay_s) or now)[2]
            att = self._truth_at(t_s - cfg.attitude_delay_s) or now
            r, omega = att[3], att[4]
        self._advance_drift(t_s, on_ground)
        e = self._drift.copy()
        if self._rate_err.any():
            er = self._rate_err
            omega = (omega[0] + float(er[0]), omega[1] + float(er[1]), omega[2] + float(er[2]))
        if self._noisy:
            w = self._white_sigma * self.rng.standard_normal(12)
            e += w[:9]
            omega = (omega[0] + float(w[9]), omega[1] + float(w[10]), omega[2] + float(w[11]))
        p = (p[0] + float(e[0]), p[1] + float(e[1]), p[2] + float(e[2]))
        v = (v[0] + float(e[3]), v[1] + float(e[4]), v[2] + float(e[5]))
        if e[6] != 0.0 or e[7] != 0.0 or e[8] != 0.0:
            r = small_rotation(r, float(e[6]), float(e[7]), float(e[8]))
        est = Estimate(t_s, p, v, r, omega)
        self._cache = (t_s, est)
        return est
