"""The moving target: a second MAVLink system flying the paper's reference (40) about home.

Reference (40), in the flight frame (NED about home, metres, ``t`` in simulated seconds since the
mock booted):

    north = sin t,   east = cos t,   altitude = 2 + 0.5 sin t   (so z_ned = -(2 + 0.5 sin t))

The target reports *position only*, as a tracker that sees it would: FOLLOW_TARGET with
``est_capabilities = 1`` (POS), ``lat/lon`` in 1e-7 deg about home (PX4's projection, see
``sitl_mock.geo``), ``alt`` in metres AMSL, velocity/acceleration/attitude fields zero, and
``timestamp`` = simulated milliseconds since boot (so a client recovers ``t``).  Optionally
LOCAL_POSITION_NED (position in x/y/z, velocity fields zero) instead.  Gaussian position noise and
dropouts are drawn from an injected generator.  Its HEARTBEAT says autopilot INVALID and type
ONBOARD_CONTROLLER, so no client takes it for a second vehicle.

Sans-I/O like the autopilot: :meth:`TargetSystem.advance` returns the datagrams that became due.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.codec import Encoder
from sitl_mock.config import HomeConfig, TargetConfig
from sitl_mock.dynamics import Vec3
from sitl_mock.geo import ned_to_lla

FOLLOW_TARGET_POS = 1  # est_capabilities bit 0: position


def reference_ned_m(t_s: float) -> Vec3:
    """Reference (40) in NED about home: (sin t, cos t, -(2 + 0.5 sin t)) m."""
    s = math.sin(t_s)
    return (s, math.cos(t_s), -(2.0 + 0.5 * s))


class TargetSystem:
    """Heartbeat at 1 Hz and position reports at ``rate_hz`` from system ``system_id``."""

    def __init__(self, cfg: TargetConfig, home: HomeConfig, rng: np.random.Generator,
                 t0_s: float = 0.0) -> None:
        self.cfg = cfg
        self.home = home
        self.rng = rng
        self.encoder = Encoder(cfg.system_id, cfg.component_id)
        self._next_report_s = t0_s
        self._next_heartbeat_s = t0_s
        self.reports_sent = 0
        self.reports_dropped = 0

    def heartbeat(self) -> bytes:
        return self.encoder.encode(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE, 3))

    def report(self, t_s: float) -> bytes:
        n, e, d = reference_ned_m(t_s)
        if self.cfg.noise_m > 0.0:
            w = self.rng.standard_normal(3) * self.cfg.noise_m
            n, e, d = n + float(w[0]), e + float(w[1]), d + float(w[2])
        t_ms = round(t_s * 1000.0)
        if self.cfg.message == "local_position_ned":
            msg = mavlink.MAVLink_local_position_ned_message(
                t_ms & 0xFFFFFFFF, n, e, d, 0.0, 0.0, 0.0)
        else:
            lat, lon, alt = ned_to_lla(n, e, d, self.home.lat_deg, self.home.lon_deg,
                                       self.home.alt_amsl_m)
            msg = mavlink.MAVLink_follow_target_message(
                t_ms, FOLLOW_TARGET_POS, round(lat * 1e7), round(lon * 1e7), alt,
                [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0], 0)
        return self.encoder.encode(msg)

    def advance(self, t_s: float) -> list[bytes]:
        """Datagrams due up to simulated ``t_s`` (each report stamped with its own due time)."""
        out: list[bytes] = []
        if not self.cfg.enabled:
            return out
        while self._next_heartbeat_s <= t_s + 1e-9:
            out.append(self.heartbeat())
            self._next_heartbeat_s += 1.0
        if self.cfg.rate_hz <= 0.0:
            return out
        period = 1.0 / self.cfg.rate_hz
        while self._next_report_s <= t_s + 1e-9:
            t_rep = self._next_report_s
            self._next_report_s += period
            if self.cfg.dropout_prob > 0.0 and self.rng.random() < self.cfg.dropout_prob:
                self.reports_dropped += 1
                continue
            out.append(self.report(t_rep))
            self.reports_sent += 1
        return out
