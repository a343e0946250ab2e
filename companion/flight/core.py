"""The flight core: the one place the mission logic of ``companion run`` lives (sans-I/O).

Fed with the session's events (``feed(event) -> actions``), it owns the phases

    connect -> streams -> target -> entry -> offboard -> arming -> flying (climb, approach,
    track) -> landing -> done

and returns actions (setpoints, commands, step records, notes, the end).  It never reads a
clock: every time is the autopilot's (time_boot_ms of the newest state sample), so the app, the
tests and replay --verify run the same lines on the same inputs and get the same setpoints.

* target: nothing is armed before the target has reported (``flight.target_timeout_s`` of
  autopilot time from the first state sample; then the run ends, not armed, not ok);
  ``--reference builtin`` needs no target and skips it.
* entry: setpoints (zero rates, zero thrust; cause ``entry``) every ``entry_period_s`` for
  ``flight.entry_stream_s``, then DO_SET_MODE OFFBOARD (1, 6); once in OFFBOARD, arm.  "In
  OFFBOARD" and "armed" are what PX4's ACCEPTED COMMAND_ACK or its heartbeat says, whichever comes
  first; a heartbeat must confirm an ACK within ``confirm_s`` and one that contradicts it ends
  the run like a failsafe.  A rejected command is reported with its MAV_RESULT name and retried
  ``attempts`` times.
* flying: one controller step (``companion.core.controller.step``) per new LOCAL_POSITION_NED
  with the newest ATTITUDE_QUATERNION, dt from time_boot_ms clamped to [dt_min_s, dt_max_s].
  The reference is the approach reference (companion/flight/approach.py) until it has met the
  target's, then the target's (companion/flight/reference.py).  SET_ATTITUDE_TARGET only when
  the step says ``transmit`` (or, as a last guard, when the link has been silent for
  ``trigger.max_silence_s`` of autopilot time: the held command again, cause ``keepalive``).
* after ``duration_s`` of tracking, or a StopRequest: AUTO.LAND (1, 4, 6), wait for the disarm.
  Only a flight that tracked and was not interrupted ends ``ok``: landing after an approach that
  never met the target, or after a StopRequest (``interrupted``), is not a success.
* leaving OFFBOARD uncommanded (a failsafe) or a reboot: transmitting stops, nothing is commanded
  again (no re-arm, no OFFBOARD re-entry); the run ends and says why.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from companion.config import Config
from companion.core import predictor as pr
from companion.core.controller import ControllerState
from companion.flight.approach import (
    ApproachParams,
    ApproachState,
)
from companion.flight.commanding import CommandsMixin
from companion.flight.delivery import DeliveryGuard, echo_period_s
from companion.flight.flying import FlyingMixin
from companion.flight.gates import GatesMixin
from companion.flight.inputs import (
    Action,
    ClockTick,
    CommandAction,
    FinishedAction,
    NoteAction,
    SetpointAction,
    StopRequest,
)
from companion.flight.metrics import TrackingMetrics
from companion.flight.options import FlightOptions
from companion.flight.reference import ReferenceTracker
from companion.flight.safety_hooks import SafetyMixin
from companion.flight.supervisor import Handover, Supervisor, Trip
from companion.flight.takeoff import SpoolUp
from companion.flight.velocity import VelocityBias, consistent_velocity
from companion.link import events as ev
from companion.params import conditioner_params, controller_params, predictor_params

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)
PHASES = ("connect", "streams", "target", "entry", "offboard", "arming", "flying", "holding", "landing",
          "done")
MAX_LINK_DELAY_S = 0.5  # a round trip beyond this is not predicted over (clamped), s


class FlightCore(FlyingMixin, CommandsMixin, SafetyMixin, GatesMixin):
    """See the module docstring; ``feed`` is the only input, actions the only output."""

    def __init__(self, cfg: Config, options: FlightOptions) -> None:
        if not cfg.vehicle.thrust_max_n > 0.0:
            raise ValueError(f"{cfg.source}: vehicle.thrust_max_n must be > 0 to fly MAVLink")
        self.cfg = cfg
        self.opt = options
        self.cp = controller_params(cfg)
        # state predictor over the vehicle's loop delay (companion/core/predictor.py)
        self.pp = predictor_params(cfg)
        self._pp_base = self.pp  # without the link's delay ([predictor] link_delay)
        self._pst = pr.initial_state()
        self._force_hat: Vec3 = ZERO3  # D_hat + Theta_hat^T varpi of the last step, N
        kp = conditioner_params(cfg)
        self.ref = ReferenceTracker(cfg, kp, options.reference)
        raw = kp is None
        # a raw report staircase (kind = "none") steps by ~v / rate: hand over within a step of it
        self.raw_reports = raw
        self.handover = (max(options.handover_m, 0.06) if raw else options.handover_m,
                         max(options.handover_m_s, 0.3) if raw else options.handover_m_s)
        self.ap = ApproachParams(cfg.flight.approach_speed_m_s,
                                 accel_m_s2=cfg.flight.approach_accel_m_s2,
                                 accel_tau_s=cfg.flight.approach_accel_tau_s)
        self.phase = "connect"
        self.sub_phase = ""  # climb / approach / track while flying
        self.metrics = TrackingMetrics(options.settle_s)
        self.offboard_failsafes = 0
        self.landed = False
        self.armed = False
        self.mode: str | None = None
        self.finished: FinishedAction | None = None
        self.interrupted = False  # a StopRequest (Ctrl-C / SIGTERM) came before the end
        self._target_wait_s: float | None = None  # autopilot time the wait for the target began
        self._link_synced = False  # a LinkTiming with the uplink's delay came (TIMESYNC converged)
        self._link_sync_noted = self._link_sync_gave_up = False
        self.autopilot_uid: int | None = None  # AUTOPILOT_VERSION.uid, when asked (mock_only)
        self._version_asked = False
        self._version_asked_s: float | None = None  # autopilot time of the last ask, s
        self.refused: str | None = None  # mock_only and not the mock: the one-line reason
        self._att: ev.AttitudeQuaternion | None = None
        self._pos: ev.LocalPosition | None = None
        self._v_bias: VelocityBias | None = None
        self._t_ms: int | None = None  # time_boot_ms of the last control step
        # bridging between state samples ([predictor] bridge_hz; companion/core/predictor.py)
        self.bridge_hz = cfg.predictor.bridge_hz if self.pp is not None else 0.0
        self._bridge = pr.BridgeState()
        self._now_s: float | None = None  # the driver's latest ClockTick, autopilot s
        self._t_ctl_s: float | None = None  # time of the last control step, autopilot s
        self._t_s: float | None = None  # newest autopilot time, s
        self._entry_start_s: float | None = None
        self._last_entry_s: float | None = None
        self._last_tx_s: float | None = None
        self._ctl: ControllerState | None = None
        self._app: ApproachState | None = None
        self._climb_goal: Vec3 | None = None
        self._spool: SpoolUp | None = None  # thrust spool-up before lift-off (takeoff.py)
        self._d_hat0: Vec3 = ZERO3  # D_hat(0) handed over at lift-off, N
        self._last_sent_thrust_n: float | None = None
        self._last_sent: tuple[Vec3, float] | None = None  # rates, thrust (N) of the last setpoint
        # ATTITUDE_TARGET echo -> cause "resend" (companion/flight/delivery.py)
        self.delivery = DeliveryGuard(cfg.link.resend_margin_s, cfg.link.resend_attempts,
                                      cfg.trigger.max_silence_s,
                                      echo_period_s=echo_period_s(cfg.link))
        self._t_armed_s: float | None = None
        self._t_track_s: float | None = None
        self._land_t_s: float | None = None
        self._pending: dict[str, tuple[int, float | None]] = {}  # command -> (attempts, retry at)
        self._unconfirmed: dict[str, float] = {}  # ACK-accepted offboard / arm -> confirm by, s
        self._takeoff_at_s: float | None = None  # arm ACK + PX4's motor idle: flying starts, s
        # safety supervisor (companion/flight/supervisor.py): look-ahead >= the vehicle's delay + lag
        sc = cfg.safety
        v = cfg.vehicle
        delay = v.rate_delay_s if v.rate_delay_s > 0 else sc.delay_s
        self.supervisor = Supervisor(sc, max(sc.lookahead_s, delay + v.rate_loop_tau_s), delay)
        # after the hand-over, watch twice the look-ahead: the commanded rotation plays out
        self._handover = Handover(sc.hold_timeout_s, sc.hold_timeout_s,
                                  2.0 * self.supervisor.lookahead_s)
        self.trip: Trip | None = None
        self.max_tilt_deg: float | None = None  # while the companion is in control, deg

    # ================================================================ input
    def feed(self, event: Any) -> list[Action]:
        """One input (a session event or a StopRequest); returns what to do, in order."""
        out: list[Action] = []
        if self.phase == "done":
            return out
        if self._safety_feed(event, out):
            return out
        handler = _HANDLERS.get(type(event).__name__)
        if handler is not None:
            handler(self, event, out)
        return out

    # ================================================================ handlers
    def _on_connected(self, e: ev.AutopilotConnected, out: list[Action]) -> None:
        if self.opt.mock_only and not self._version_asked:
            self._version_asked = True
            out.append(CommandAction("version"))
        if self.phase == "connect":
            self._go("streams", out, f"autopilot {e.sysid}/{e.compid} connected; waiting for "
                     "LOCAL_POSITION_NED and ATTITUDE_QUATERNION")

    def _on_lost(self, e: ev.AutopilotLost, out: list[Action]) -> None:
        out.append(NoteAction("warning", f"no autopilot heartbeat for {e.silence_s:.1f} s"))
        if self.phase not in ("connect", "streams"):  # PX4 has failsafed by now (COM_OF_LOSS_T)
            self._finish(False, f"autopilot lost for {e.silence_s:.1f} s in phase {self.phase}: "
                         "control stays with the autopilot", out)

    def _on_attitude(self, e: ev.AttitudeQuaternion, out: list[Action]) -> None:
        self._att = e
        self._clock(e.time_boot_ms)

    def _on_target(self, e: ev.TargetReport, out: list[Action]) -> None:
        first = not self.ref.has_reports
        if self.ref.add(e, self._t_s) and first:
            out.append(NoteAction("info", f"first target report ({e.source} of system {e.sysid}, "
                                  f"{e.time_source} time)"))

    def _on_tick(self, e: ClockTick, out: list[Action]) -> None:
        """Between state samples: a control step on the predictor's bridge, at bridge_hz."""
        if self._now_s is None or e.t_s > self._now_s:
            self._now_s = e.t_s
        if e.step and self._pos is not None:
            # the stream PX4 needs to enter and stay in OFFBOARD goes out on the autopilot's
            # clock, not only when a state sample arrives: a downlink gap must not starve it
            if self.phase in ("entry", "offboard", "arming"):
                self._entry_setpoint(e.t_s, out)
            elif self.phase == "flying" and self.sub_phase == "spoolup":
                self._spool_send(e.t_s, out)
        flying = self.phase == "flying" or (self._land_not_taken() and self._airborne_control())
        if self.bridge_hz <= 0.0 or not flying or self._pos is None or not e.step \
                or self._t_ctl_s is None or e.t_s - self._t_ctl_s < 1.0 / self.bridge_hz - 1e-9:
            return
        target = self.ref.at(e.t_s) if (self.ref.has_reports or self.opt.reference == "builtin") \
            else None
        self._control(self._pos, e.t_s, target, out)

    def _on_position(self, e: ev.LocalPosition, out: list[Action]) -> None:
        tau = self.cfg.vehicle.velocity_bias_tau_s
        if tau > 0.0:  # v consistent with p below 1 / tau (companion/flight/velocity.py)
            self._v_bias, v = consistent_velocity(self._v_bias, tau, e.time_boot_ms / 1000.0,
                                                  e.p_ned_m, e.v_ned_m_s)
            e = dataclasses.replace(e, v_ned_m_s=v)
        self._pos = e
        self._clock(e.time_boot_ms)
        t = e.time_boot_ms / 1000.0
        if self.bridge_hz > 0.0 and self._now_s is not None and self._now_s > t:
            t = self._now_s  # the sample is this old already: act for now
        target = self.ref.at(t) if (self.ref.has_reports or self.opt.reference == "builtin") \
            else None
        self._retry_due(t, out)
        self._confirm_due(t, out)
        if self.phase == "streams" and self._att is not None:
            self._target_wait_s = t
            if self.opt.reference == "builtin":
                self.phase = "target"
            else:
                self._go("target", out, f"waiting up to {self.cfg.flight.target_timeout_s:g} s "
                         f"for the target's {self._report_kind()} reports before arming")
        if self.phase == "target":
            self._wait_for_target(t, out)
        if self.phase in ("entry", "offboard", "arming"):
            self._entry_setpoint(t, out)
            if self.phase == "entry" and t - (self._entry_start_s or t) >= \
                    self.cfg.flight.entry_stream_s - 1e-9:
                self._go("offboard", out, "requesting OFFBOARD (DO_SET_MODE 1, 6)")
                self._submit("offboard", out)
        elif self.phase == "flying":
            self._control(e, t, target, out)
        elif self.phase == "landing":
            if self._land_not_taken():  # PX4 still flies our setpoints: keep them coming
                if self._airborne_control():
                    self._control(e, t, target, out)
                else:  # on the ground (a stop while arming or spooling up): no thrust ramp
                    self._entry_setpoint(t, out)
            if self._land_t_s is not None and t - self._land_t_s > self.cfg.flight.land_timeout_s:
                self._finish(False, f"no disarm within {self.cfg.flight.land_timeout_s} s of "
                             "AUTO.LAND", out)

    def _on_landed_state(self, e: ev.LandedState, out: list[Action]) -> None:
        out.append(NoteAction("info", f"landed state {e.name}"))

    def _on_reboot(self, e: ev.AutopilotRebooted, out: list[Action]) -> None:
        self._finish(False, f"autopilot rebooted (time_boot_ms {e.time_boot_ms_before} -> "
                     f"{e.time_boot_ms_after}): setpoints stopped; not re-arming or re-entering "
                     "OFFBOARD", out)

    def _on_echo(self, e: ev.AttitudeTargetEcho, out: list[Action]) -> None:
        self.delivery.on_echo(e.omega_frd_rad_s)

    def _on_link_timing(self, e: ev.LinkTiming, out: list[Action]) -> None:
        self.delivery.rtt_s = min(max(e.rtt_autopilot_s, 0.0), 1.0)  # a wild RTT waits <= 1 s
        mode = self.cfg.predictor.link_delay
        if self._pp_base is not None and mode in ("rtt", "uplink"):
            # a sample is stamped when sent and its command acts after the uplink and the
            # vehicle's own delay: on the samples' clock that is t + RTT + D (issue 13 item 3);
            # on the autopilot's clock now (the driver's ClockTick once TIMESYNC converged,
            # "uplink") it is t + uplink + D
            link = e.rtt_autopilot_s
            if mode == "uplink" and e.uplink_median_s is not None:
                link = e.uplink_median_s * e.clock_rate
                self._link_synced = True
            link = min(max(link, 0.0), MAX_LINK_DELAY_S)
            self.pp = dataclasses.replace(self._pp_base, delay_s=self._pp_base.delay_s + link,
                                          horizon_s=self._pp_base.horizon_s + link)

    def _on_stop(self, e: StopRequest, out: list[Action]) -> None:
        if self.phase != "landing":  # a stop while landing after the mission changes nothing
            self.interrupted = True
        if self.phase in ("flying", "arming", "offboard") and (self.armed or self.phase == "flying"):
            self._land(f"stop requested ({e.reason})", out)
        elif self.phase != "landing":
            self._finish(False, f"stopped before take-off ({e.reason})", out)

    # ================================================================ helpers
    def _clock(self, time_boot_ms: int) -> None:
        t = time_boot_ms / 1000.0
        if self._t_s is None or t > self._t_s:
            self._t_s = t

    def _go(self, phase: str, out: list[Action], text: str) -> None:
        self.phase = phase
        out.append(NoteAction("phase", text))

    def _entry_setpoint(self, t: float, out: list[Action]) -> None:
        if self._last_entry_s is None or t - self._last_entry_s >= self.opt.entry_period_s - 1e-9:
            self._last_entry_s = t
            out.append(SetpointAction(t, ZERO3, 0.0, "entry"))
            self._last_tx_s = t
            self.metrics.count_sent("entry")

    def _send(self, t: float, omega: Vec3, thrust_n: float, cause: str, out: list[Action]) -> None:
        lim = self.cfg.limits.rate_max_rad_s
        w = tuple(min(max(x, -lim), lim) if lim > 0 else x for x in omega)
        thrust_norm = min(max(thrust_n / self.cfg.vehicle.thrust_max_n, 0.0), 1.0)
        if not (all(math.isfinite(x) for x in w) and math.isfinite(thrust_n)):
            out.append(NoteAction("warning", "non-finite setpoint withheld"))
            return
        out.append(SetpointAction(t, w, thrust_norm, cause))  # type: ignore[arg-type]
        self._last_sent_thrust_n = thrust_norm * self.cfg.vehicle.thrust_max_n
        self._last_sent = (w, self._last_sent_thrust_n)  # type: ignore[assignment]
        self.delivery.on_send(t, w, cause == "resend")  # type: ignore[arg-type]
        if self.pp is not None:  # what the vehicle will fly from t + delay on
            self._pst = pr.record_command(self._pst, pr.Command(
                t, w, thrust_norm * self.cfg.vehicle.thrust_max_n))  # type: ignore[arg-type]
        self._last_tx_s = t
        self.metrics.count_sent(cause)

    def _land_not_taken(self) -> bool:
        """Landing asked for, but neither its COMMAND_ACK nor a heartbeat says PX4 took it.

        Until then PX4 is in OFFBOARD and leaves it COM_OF_LOSS_T (1 s) after the last setpoint
        arrived: on a lossy link the DO_SET_MODE or its ACK can be lost and retried for longer,
        so the controller keeps flying (and the keep-alive keeps setpoints arriving) meanwhile.
        """
        return self.phase == "landing" and "land" in self._pending and self.mode == "OFFBOARD" \
            and self.trip is None

    def _airborne_control(self) -> bool:
        """The paper's controller flies the vehicle (past the spool-up on the ground)."""
        return self._app is not None and self.sub_phase != "spoolup"

    def _land(self, why: str, out: list[Action]) -> None:
        self._pending.clear()
        self._land_t_s = self._t_s
        self._go("landing", out, f"{why}; AUTO.LAND (DO_SET_MODE 1, 4, 6), waiting for the disarm")
        self._submit("land", out)

    def _finish(self, ok: bool, reason: str, out: list[Action]) -> None:
        if self.trip is not None:  # a safety trip ends every run as a failure, with its reason
            ok, reason = False, f"{self.trip.text}; {reason}"
        self._pending.clear()
        self.phase = "done"
        self.finished = FinishedAction(ok, reason)
        out.append(self.finished)

    # ================================================================ summary
    def summary(self) -> dict[str, Any]:
        s = self.metrics.summary()
        s.update({"offboard_failsafes": self.offboard_failsafes, "landed": self.landed,
                  "phase": self.phase, "reason": self.finished.reason if self.finished else None,
                  "interrupted": self.interrupted,
                  "reports_used": self.ref.reports_used, "max_tilt_deg": self.max_tilt_deg,
                  "safety_trip": self.trip.reason if self.trip else None,
                  "resends": self.metrics.sent_by_cause.get("resend", 0),
                  "echoes": {"seen": self.delivery.echoes_seen,
                             "matched": self.delivery.echoes_matched,
                             "matched_older": self.delivery.echoes_matched_older}})
        return s


_HANDLERS: dict[str, Callable[[FlightCore, Any, list[Action]], None]] = {
    "AutopilotConnected": FlightCore._on_connected,
    "AutopilotLost": FlightCore._on_lost,
    "AttitudeQuaternion": FlightCore._on_attitude,
    "TargetReport": FlightCore._on_target,
    "LocalPosition": FlightCore._on_position,
    "ClockTick": FlightCore._on_tick,
    "CommandAck": FlightCore._on_ack,
    "CommandTimeout": FlightCore._on_timeout,
    "ModeChanged": FlightCore._on_mode,
    "ArmedChanged": FlightCore._on_armed,
    "LandedState": FlightCore._on_landed_state,
    "AutopilotRebooted": FlightCore._on_reboot,
    "AutopilotVersion": FlightCore._on_version,
    "StopRequest": FlightCore._on_stop,
    "AttitudeTargetEcho": FlightCore._on_echo,
    "LinkTiming": FlightCore._on_link_timing,
}
