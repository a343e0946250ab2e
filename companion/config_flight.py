"""The flight's own config sections (ours, not the paper's): ``[flight]``, ``[predictor]``,
``[safety]``, ``[link]``.  Loaded and checked by companion/config.py like every section, which
re-exports them (``from companion.config import FlightConfig`` keeps working).
"""

from __future__ import annotations

from dataclasses import dataclass

from companion.config_spec import Vec3, _spec


@dataclass(frozen=True, slots=True)
class PredictorConfig:
    """State predictor over the vehicle's loop delay (ours; the paper has no delay).

    ``smith``: the controller sees the measured state propagated over ``horizon_scale x
    vehicle.rate_delay_s`` through the nominal model with the commands already sent
    (companion/core/predictor.py); with ``bridge_hz`` > 0 it also steps between state samples,
    predicting from the newest one over its age.  Optional section: absent means ``kind = "none"``.
    """

    kind: str = _spec(choices=("none", "smith"), required=False, default="none")
    horizon_scale: float = _spec(nonneg=True, required=False, default=1.0)
    substep_s: float = _spec(positive=True, required=False, default=0.005)
    # control steps per second between state samples (0: one step per sample): over a narrow
    # downlink the predictor bridges from the newest sample (issue 13)
    bridge_hz: float = _spec(nonneg=True, required=False, default=0.0)
    # the phasing out of a new sample's step in the bridged state, s (0: none)
    blend_tau_s: float = _spec(nonneg=True, required=False, default=0.05)
    # "rtt": add the link's round trip (TIMESYNC, companion/link/timesync.py) to the delay the
    # predictor models and to its horizon, as it is measured; "uplink": once the TIMESYNC
    # clock offset has converged, run on the autopilot's time now (each sample's own age is
    # then measured, not modelled) and add only the uplink's one-way delay (a jittery
    # downlink then no longer blurs when a command lands); the round trip until then;
    # "none": the vehicle's delay only
    link_delay: str = _spec(choices=("none", "rtt", "uplink"), required=False, default="none")


@dataclass(frozen=True, slots=True)
class FlightConfig:
    """What ``companion run`` needs beyond the controller: the target, the mission, timeouts."""

    target_sysid: int = _spec()  # MAVLink system id of the moving target's reports
    reference_offset_ned_m: Vec3 = _spec(length=3)  # reference = target position + this, m
    takeoff_altitude_m: float = _spec(positive=True)  # climb to this height above home first, m
    approach_speed_m_s: float = _spec(positive=True)  # speed of the reference when approaching, m/s
    dt_min_s: float = _spec(positive=True)  # clamp of dt from autopilot timestamps, s
    dt_max_s: float = _spec(positive=True)
    connect_timeout_s: float = _spec(positive=True)  # no autopilot heartbeat within this: error
    entry_stream_s: float = _spec(positive=True)  # setpoints streamed before DO_SET_MODE OFFBOARD
    land_timeout_s: float = _spec(positive=True)  # wait this long for the disarm after LAND
    # LOCAL_POSITION_NED and ATTITUDE_QUATERNION requested at this rate; the flight core steps
    # once per LOCAL_POSITION_NED, so this is also the control rate, Hz
    state_stream_hz: float = _spec(positive=True)
    # acceleration bound of the take-off / approach reference, m/s^2 (its steps reach the body
    # rates through alpha_dot and filter (31): a slow vehicle wants it gentle)
    approach_accel_m_s2: float = _spec(positive=True, required=False, default=1.5)
    # lag on the approach reference's acceleration, s (0: none): p_d C^2 (flight/approach.py)
    approach_accel_tau_s: float = _spec(nonneg=True, required=False, default=0.0)
    # no target report within this (autopilot time, from the first state sample): not arming,
    # the run ends non-zero (--reference builtin needs no target), s
    target_timeout_s: float = _spec(positive=True, required=False, default=10.0)
    # [predictor] link_delay = "uplink": arm only once the TIMESYNC clock has converged, or
    # after this long (autopilot time from the first state sample; then over the round trip), s
    link_sync_timeout_s: float = _spec(positive=True, required=False, default=15.0)


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """Limits of the safety supervisor (companion/flight/supervisor.py; ours, not the paper's).

    Passing one while the companion flies: one last setpoint (zero body rates, hover thrust),
    then AUTO.LOITER (hold), AUTO.LAND if holding is refused, and the run exits non-zero.
    Optional section: absent means these defaults.  A limit set huge switches its check off.
    """

    max_tilt_deg: float = _spec(positive=True, required=False, default=40.0)  # tilt now, deg
    # tilt + measured tilt rate x lookahead_s + what the commands of the last delay_s add, deg
    predicted_tilt_deg: float = _spec(positive=True, required=False, default=45.0)
    # look-ahead of that prediction: the vehicle's delay + rate lag (PX4 SIH ~0.05 + 0.1 s); the
    # supervisor uses at least vehicle.rate_delay_s + vehicle.rate_loop_tau_s, s
    lookahead_s: float = _spec(nonneg=True, required=False, default=0.15)
    # the vehicle's pure delay of a body-rate command, over which the commands already sent still
    # act (vehicle.rate_delay_s replaces it when identified), s
    delay_s: float = _spec(nonneg=True, required=False, default=0.05)
    # a commanded body rate beyond this (~2 x PX4's MC_ROLLRATE_MAX 3.8): the vehicle cannot
    # follow it (PX4 does not clamp offboard rates) and the prediction above no longer holds, rad/s
    max_command_rad_s: float = _spec(positive=True, required=False, default=7.0)
    # trip when more than this fraction of the control steps of the last saturation_window_s had
    # a commanded body rate at the rate limit (> 1: off), dimensionless
    saturation_fraction: float = _spec(positive=True, required=False, default=0.5)
    saturation_window_s: float = _spec(positive=True, required=False, default=1.0)  # s
    # the rate limit counted when [limits] rate_max_rad_s = 0 (PX4 MC_ROLLRATE_MAX ~ 3.8), rad/s
    saturation_rate_rad_s: float = _spec(positive=True, required=False, default=3.5)
    max_error_m: float = _spec(positive=True, required=False, default=3.0)  # ||e_p|| (14), m
    # divergence: peak ||e_p|| of the newer half of this window > divergence_ratio x the peak of
    # its older half (a ramp from zero grows at most 2x), counted once that older peak is at
    # least divergence_min_m (a transient from rest looks exponential at first), s / - / m
    divergence_window_s: float = _spec(positive=True, required=False, default=1.0)
    divergence_ratio: float = _spec(positive=True, required=False, default=2.5)
    divergence_min_m: float = _spec(nonneg=True, required=False, default=0.2)
    # no AUTO.LOITER reported within this after the trip (PX4's mode comes with its 1 Hz
    # heartbeat): AUTO.LAND; and as long again for AUTO.LAND, autopilot s
    hold_timeout_s: float = _spec(positive=True, required=False, default=2.0)


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """The radio link telemetry and setpoints share (ours; companion/link/downlink.py).

    Optional section: absent means no capacity known, no limit: the streams of today.  With a
    capacity, the downlink plan asks only for what the flight reads, at rates that keep uplink +
    downlink within ``max_share`` of it, and switches the rest off.
    """

    # bytes per second the link carries, both directions together (0 = unknown: no limit), B/s
    capacity_bytes_s: float = _spec(nonneg=True, required=False, default=0.0)
    # share of it the flight may use, uplink + downlink, dimensionless (0, 1]
    max_share: float = _spec(positive=True, required=False, default=1.0)
    # setpoints per second the plan reserves uplink for (0 = the entry stream's 20 Hz, or
    # trigger.periodic_hz when streaming periodically), 1/s
    uplink_setpoints_hz: float = _spec(nonneg=True, required=False, default=0.0)
    # downlink bytes per second the plan must leave for traffic the companion does not ask for
    # (e.g. the target's FOLLOW_TARGET reports when they share the link: 20 Hz x 105 B), B/s
    other_downlink_bytes_s: float = _spec(nonneg=True, required=False, default=0.0)
    # one TIMESYNC exchange this often (0 = off), s
    timesync_period_s: float = _spec(nonneg=True, required=False, default=1.0)
    # ATTITUDE_TARGET (the echo of each setpoint PX4 took) asked for at this rate with a capacity
    # (without one PX4's onboard default, 10 Hz, streams), Hz: ~49 B per echo
    echo_hz: float = _spec(positive=True, required=False, default=10.0)
    # a setpoint whose ATTITUDE_TARGET echo is missing after RTT + 1 / echo_hz + this is re-sent, s
    resend_margin_s: float = _spec(nonneg=True, required=False, default=0.05)
    # resends per setpoint while the link is known to work (0 = never re-send), count
    resend_attempts: int = _spec(required=False, default=2)

    @property
    def plans_downlink(self) -> bool:
        """A downlink plan is made (companion.app.downlink_plan) only for a known capacity; the
        echo's period and the plan's streams follow from it then, PX4's defaults otherwise."""
        return self.capacity_bytes_s > 0
