"""The flight core: the one place the mission logic of ``companion run`` lives (sans-I/O).

Fed with the session's events (``feed(event) -> actions``), it owns the phases

    connect -> streams -> entry -> offboard -> arming -> flying (climb, approach, track)
    -> landing -> done

and returns actions (setpoints, commands, step records, notes, the end).  It never reads a
clock: every time is the autopilot's (time_boot_ms of the newest state sample), so the app, the
tests and replay --verify run the same lines on the same inputs and get the same setpoints.

* entry: setpoints (zero rates, zero thrust; cause ``entry``) every ``entry_period_s`` for
  ``flight.entry_stream_s``, then DO_SET_MODE OFFBOARD (1, 6); once in OFFBOARD, arm.  A rejected
  command is reported with its MAV_RESULT name and retried ``attempts`` times.
* flying: one controller step (``companion.core.controller.step``) per new LOCAL_POSITION_NED
  with the newest ATTITUDE_QUATERNION, dt from time_boot_ms clamped to [dt_min_s, dt_max_s].
  The reference is the approach reference (companion/flight/approach.py) until it has met the
  target's, then the target's (companion/flight/reference.py).  SET_ATTITUDE_TARGET only when
  the step says ``transmit`` (or, as a last guard, when the link has been silent for
  ``trigger.max_silence_s`` of autopilot time: the held command again, cause ``keepalive``).
* after ``duration_s`` of tracking, or a StopRequest: AUTO.LAND (1, 4, 6), wait for the disarm.
* leaving OFFBOARD uncommanded (a failsafe) or a reboot: transmitting stops, nothing is commanded
  again (no re-arm, no OFFBOARD re-entry); the run ends and says why.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from companion.config import Config
from companion.core.controller import ControllerState, Measurement, init_state, step
from companion.core.fuzzy import theta_norm
from companion.flight.approach import (
    ApproachParams,
    ApproachState,
    approach_step,
    distance_m,
    start_approach,
    switch_goal,
)
from companion.flight.inputs import (
    Action,
    CommandAction,
    FinishedAction,
    NoteAction,
    SetpointAction,
    StepAction,
    StopRequest,
)
from companion.flight.metrics import TrackingMetrics
from companion.flight.reference import ReferenceTracker
from companion.frames import rotation_from_q_wxyz
from companion.link import events as ev
from companion.params import conditioner_params, controller_params

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)
PHASES = ("connect", "streams", "entry", "offboard", "arming", "flying", "landing", "done")


@dataclass(frozen=True, slots=True)
class FlightOptions:
    """Mission settings beyond the config file (times are autopilot seconds)."""

    reference: str = "follow-target"  # follow-target | local-position | builtin
    duration_s: float = 20.0  # tracking time before landing, s
    settle_s: float = 5.0  # metrics start this long after tracking began, s
    entry_period_s: float = 0.05  # entry setpoint period (PX4 needs > 2 Hz), s
    attempts: int = 3  # submissions of a rejected OFFBOARD / arm / land command
    retry_s: float = 1.0  # wait before re-submitting a rejected command, s
    approach_timeout_s: float = 60.0  # take-off + approach must meet the target within this, s
    climb_tolerance_m: float = 0.15  # climb done within this of the take-off point, m
    handover_m: float = 0.003  # approach reference this close to the target's: track, m
    handover_m_s: float = 0.02  # ... and this close in velocity, m/s

    def __post_init__(self) -> None:
        if self.reference not in ("follow-target", "local-position", "builtin"):
            raise ValueError(f"--reference must be follow-target, local-position or builtin, "
                             f"got {self.reference!r}")
        if not self.duration_s > 0:
            raise ValueError(f"--duration must be > 0, got {self.duration_s}")


class FlightCore:
    """See the module docstring; ``feed`` is the only input, actions the only output."""

    def __init__(self, cfg: Config, options: FlightOptions) -> None:
        if not cfg.vehicle.thrust_max_n > 0.0:
            raise ValueError(f"{cfg.source}: vehicle.thrust_max_n must be > 0 to fly MAVLink")
        self.cfg = cfg
        self.opt = options
        self.cp = controller_params(cfg)
        kp = conditioner_params(cfg)
        self.ref = ReferenceTracker(cfg, kp, options.reference)
        raw = kp is None
        # a raw report staircase (kind = "none") steps by ~v / rate: hand over within a step of it
        self.raw_reports = raw
        self.handover = (max(options.handover_m, 0.06) if raw else options.handover_m,
                         max(options.handover_m_s, 0.3) if raw else options.handover_m_s)
        self.ap = ApproachParams(cfg.flight.approach_speed_m_s)
        self.phase = "connect"
        self.sub_phase = ""  # climb / approach / track while flying
        self.metrics = TrackingMetrics(options.settle_s)
        self.offboard_failsafes = 0
        self.landed = False
        self.armed = False
        self.mode: str | None = None
        self.finished: FinishedAction | None = None
        self._att: ev.AttitudeQuaternion | None = None
        self._pos: ev.LocalPosition | None = None
        self._t_ms: int | None = None  # time_boot_ms of the last control step
        self._t_s: float | None = None  # newest autopilot time, s
        self._entry_start_s: float | None = None
        self._last_entry_s: float | None = None
        self._last_tx_s: float | None = None
        self._ctl: ControllerState | None = None
        self._app: ApproachState | None = None
        self._climb_goal: Vec3 | None = None
        self._t_armed_s: float | None = None
        self._t_track_s: float | None = None
        self._land_t_s: float | None = None
        self._pending: dict[str, tuple[int, float | None]] = {}  # command -> (attempts, retry at)

    # ================================================================ input
    def feed(self, event: Any) -> list[Action]:
        """One input (a session event or a StopRequest); returns what to do, in order."""
        out: list[Action] = []
        if self.phase == "done":
            return out
        handler = _HANDLERS.get(type(event).__name__)
        if handler is not None:
            handler(self, event, out)
        return out

    # ================================================================ handlers
    def _on_connected(self, e: ev.AutopilotConnected, out: list[Action]) -> None:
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

    def _on_position(self, e: ev.LocalPosition, out: list[Action]) -> None:
        self._pos = e
        self._clock(e.time_boot_ms)
        t = e.time_boot_ms / 1000.0
        target = self.ref.at(t) if (self.ref.has_reports or self.opt.reference == "builtin") \
            else None
        self._retry_due(t, out)
        if self.phase == "streams" and self._att is not None:
            self._entry_start_s = t
            self._go("entry", out, f"streaming entry setpoints for {self.cfg.flight.entry_stream_s} s")
        if self.phase in ("entry", "offboard", "arming"):
            self._entry_setpoint(t, out)
            if self.phase == "entry" and t - (self._entry_start_s or t) >= \
                    self.cfg.flight.entry_stream_s - 1e-9:
                self._go("offboard", out, "requesting OFFBOARD (DO_SET_MODE 1, 6)")
                self._submit("offboard", out)
        elif self.phase == "flying":
            self._control(e, t, target, out)
        elif self.phase == "landing" and self._land_t_s is not None \
                and t - self._land_t_s > self.cfg.flight.land_timeout_s:
            self._finish(False, f"no disarm within {self.cfg.flight.land_timeout_s} s of AUTO.LAND", out)

    def _on_ack(self, e: ev.CommandAck, out: list[Action]) -> None:
        name = {176: "mode", 400: "arm"}.get(e.command)
        if name is None:
            return
        if e.accepted:
            return
        which = self._pending_for(e.command)
        out.append(NoteAction("warning", f"{e.command_name} rejected: {e.result_name} "
                              f"(result {e.result})"))
        if which is not None:
            self._rejected(which, f"{e.command_name} {e.result_name}", out)

    def _on_timeout(self, e: ev.CommandTimeout, out: list[Action]) -> None:
        which = self._pending_for(e.command)
        out.append(NoteAction("warning", f"{e.command_name}: no COMMAND_ACK after {e.attempts} tries"))
        if which is not None:
            self._rejected(which, f"{e.command_name} unanswered", out)

    def _on_mode(self, e: ev.ModeChanged, out: list[Action]) -> None:
        self.mode = e.mode
        out.append(NoteAction("mode", f"mode {e.previous} -> {e.mode}"))
        if e.mode == "OFFBOARD" and self.phase == "offboard":
            self._pending.pop("offboard", None)
            self._go("arming", out, "in OFFBOARD; arming")
            self._submit("arm", out)
        elif e.mode == "AUTO.LAND" and self.phase == "landing":
            self._pending.pop("land", None)
        elif e.previous == "OFFBOARD" and self.phase == "landing":  # before our LAND took
            self.offboard_failsafes += 1
            out.append(NoteAction("warning", f"autopilot left OFFBOARD for {e.mode} while our "
                                  "AUTO.LAND was pending"))
        elif e.previous == "OFFBOARD" and self.phase in ("arming", "flying"):
            self.offboard_failsafes += 1
            self._finish(False, f"autopilot left OFFBOARD for {e.mode} (failsafe?): setpoints "
                         "stopped, control stays with the autopilot", out)

    def _on_armed(self, e: ev.ArmedChanged, out: list[Action]) -> None:
        self.armed = e.armed
        if e.armed and self.phase == "arming":
            self._pending.pop("arm", None)
            self._t_armed_s = self._t_s
            self._go("flying", out, "armed; taking off")
        elif not e.armed and self.phase == "landing":
            self.landed = True
            self._finish(True, "landed and disarmed", out)
        elif not e.armed and self.phase == "flying":
            self._finish(False, "disarmed in flight by the autopilot", out)

    def _on_landed_state(self, e: ev.LandedState, out: list[Action]) -> None:
        out.append(NoteAction("info", f"landed state {e.name}"))

    def _on_reboot(self, e: ev.AutopilotRebooted, out: list[Action]) -> None:
        self._finish(False, f"autopilot rebooted (time_boot_ms {e.time_boot_ms_before} -> "
                     f"{e.time_boot_ms_after}): setpoints stopped; not re-arming or re-entering "
                     "OFFBOARD", out)

    def _on_stop(self, e: StopRequest, out: list[Action]) -> None:
        if self.phase in ("flying", "arming", "offboard") and (self.armed or self.phase == "flying"):
            self._land(f"stop requested ({e.reason})", out)
        elif self.phase != "landing":
            self._finish(False, f"stopped before take-off ({e.reason})", out)

    # ================================================================ flying
    def _control(self, e: ev.LocalPosition, t: float, target: Any, out: list[Action]) -> None:
        if self._att is None:
            return
        fl = self.cfg.flight
        p = e.p_ned_m
        if self._app is None:  # first step after arming: the reference starts here, at rest
            self._app = start_approach(t, p)
            self._climb_goal = (p[0], p[1], p[2] - fl.takeoff_altitude_m)
            self.sub_phase = "climb"
        p_ref, v_ref, v_ctl = self._reference(t, target, out)
        r = rotation_from_q_wxyz(self._att.q_wxyz)
        m = Measurement(p, e.v_ned_m_s, r, p_ref, v_ctl)
        if self._ctl is None:
            self._ctl = init_state(self.cp, m, t)
            dt = 0.0
        else:
            dt = (e.time_boot_ms - (self._t_ms or e.time_boot_ms)) / 1000.0
            dt = min(max(dt, fl.dt_min_s), fl.dt_max_s)
        self._t_ms = e.time_boot_ms
        self._ctl, o = step(self.cp, self._ctl, m, dt)
        cause = o.cause if o.transmit else ""
        if not cause and self._last_tx_s is not None and \
                t - self._last_tx_s >= self.cfg.trigger.max_silence_s - 1e-9:
            cause = "keepalive"  # autopilot-time guard; the controller's clock is clamped
        if cause:
            self._send(t, o.omega_frd_rad_s, o.thrust_n, cause, out)
        tracking = self.sub_phase == "track"
        ep_norm = math.sqrt(o.e_p_m[0] ** 2 + o.e_p_m[1] ** 2 + o.e_p_m[2] ** 2)
        if tracking and self._t_track_s is not None:
            self.metrics.add(t - self._t_track_s, ep_norm, bool(cause))
        out.append(StepAction(t, {
            "t_s": t, "dt_s": dt, "phase": self.sub_phase, "p_ned_m": p, "p_d_ned_m": p_ref,
            "v_d_ned_m_s": v_ref, "p_d_dot_hat_m_s": o.p_ref_dot_hat_m_s, "e_p_m": o.e_p_m,
            "e_v_m_s": o.e_v_m_s, "thrust_n": o.thrust_n, "thrust_cmd_n": o.thrust_cmd_n,
            "omega_frd_rad_s": o.omega_frd_rad_s, "omega_hat_rad_s": o.omega_hat_rad_s,
            "theta_norm": theta_norm(self._ctl.theta), "d_hat_n": o.d_hat_n,
            "trigger_value": o.trigger_value, "cause": cause,
            "p_target_ned_m": target.p_ned_m if target is not None else None,
            "v_target_ned_m_s": target.v_ned_m_s if target is not None else None,
        }))
        if tracking and self._t_track_s is not None and t - self._t_track_s >= self.opt.duration_s:
            self._land(f"{self.opt.duration_s:g} s of tracking done", out)
        elif not tracking and self._t_armed_s is not None and \
                t - self._t_armed_s > self.opt.approach_timeout_s:
            self._land(f"approach did not meet the target within {self.opt.approach_timeout_s} s", out)

    def _reference(self, t: float, target: Any, out: list[Action]) -> tuple[Vec3, Vec3, Vec3 | None]:
        """(p_d, its velocity, Measurement.v_ref) for this step, per sub-phase."""
        use_v = self.ref._use_kf_velocity
        if self.sub_phase == "track" and target is not None:
            return target.p_ned_m, target.v_ned_m_s, target.v_for_controller
        assert self._app is not None and self._climb_goal is not None
        if self.sub_phase == "climb":
            self._app = approach_step(self.ap, self._app, t, self._climb_goal, ZERO3)
            if distance_m(self._app.p_ned_m, self._climb_goal) < self.opt.climb_tolerance_m:
                self.sub_phase = "approach"
                self._app = switch_goal(self._app)
                out.append(NoteAction("phase", "take-off altitude reached; approaching the target"))
        elif target is not None:
            if self.raw_reports:  # a staircase's displacement is no velocity: use the estimate
                self._app = switch_goal(self._app)
            self._app = approach_step(self.ap, self._app, t, target.p_ned_m, target.v_ned_m_s)
            if distance_m(self._app.p_ned_m, target.p_ned_m) < self.handover[0] and \
                    distance_m(self._app.v_ned_m_s, target.v_ned_m_s) < self.handover[1]:
                self.sub_phase = "track"
                self._t_track_s = t
                out.append(NoteAction("phase", f"tracking the target for {self.opt.duration_s:g} s"))
                return target.p_ned_m, target.v_ned_m_s, target.v_for_controller
        else:  # approach without reports yet: hold the take-off point
            self._app = switch_goal(self._app) if self._app.goal_ned_m != self._climb_goal \
                else self._app
            self._app = approach_step(self.ap, self._app, t, self._climb_goal, ZERO3)
        p_a, v_a = self._app.p_ned_m, self._app.v_ned_m_s
        return p_a, v_a, (v_a if use_v else None)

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
        self._last_tx_s = t
        self.metrics.count_sent(cause)

    def _submit(self, name: str, out: list[Action]) -> None:
        attempts = self._pending.get(name, (0, None))[0] + 1
        self._pending[name] = (attempts, None)
        out.append(CommandAction(name))

    def _pending_for(self, command: int) -> str | None:
        names = ("offboard", "land") if command == 176 else ("arm",)
        for n in names:
            if n in self._pending and self._pending[n][1] is None:
                return n
        return None

    def _rejected(self, name: str, why: str, out: list[Action]) -> None:
        attempts, _ = self._pending[name]
        if attempts >= self.opt.attempts:
            self._pending.pop(name)
            if name == "land":
                self._finish(False, f"AUTO.LAND refused ({why}); vehicle left to the autopilot", out)
            elif self.armed:
                self._land(f"{name} failed after {attempts} tries ({why})", out)
            else:
                self._finish(False, f"{name} failed after {attempts} tries ({why})", out)
            return
        self._pending[name] = (attempts, (self._t_s or 0.0) + self.opt.retry_s)

    def _retry_due(self, t: float, out: list[Action]) -> None:
        for name, (attempts, due) in list(self._pending.items()):
            if due is not None and t >= due:
                out.append(NoteAction("info", f"retrying {name} (attempt {attempts + 1})"))
                self._submit(name, out)

    def _land(self, why: str, out: list[Action]) -> None:
        self._pending.clear()
        self._land_t_s = self._t_s
        self._go("landing", out, f"{why}; AUTO.LAND (DO_SET_MODE 1, 4, 6), waiting for the disarm")
        self._submit("land", out)

    def _finish(self, ok: bool, reason: str, out: list[Action]) -> None:
        self._pending.clear()
        self.phase = "done"
        self.finished = FinishedAction(ok, reason)
        out.append(self.finished)

    # ================================================================ summary
    def summary(self) -> dict[str, Any]:
        s = self.metrics.summary()
        s.update({"offboard_failsafes": self.offboard_failsafes, "landed": self.landed,
                  "phase": self.phase, "reason": self.finished.reason if self.finished else None,
                  "reports_used": self.ref.reports_used})
        return s


_HANDLERS: dict[str, Callable[[FlightCore, Any, list[Action]], None]] = {
    "AutopilotConnected": FlightCore._on_connected,
    "AutopilotLost": FlightCore._on_lost,
    "AttitudeQuaternion": FlightCore._on_attitude,
    "TargetReport": FlightCore._on_target,
    "LocalPosition": FlightCore._on_position,
    "CommandAck": FlightCore._on_ack,
    "CommandTimeout": FlightCore._on_timeout,
    "ModeChanged": FlightCore._on_mode,
    "ArmedChanged": FlightCore._on_armed,
    "LandedState": FlightCore._on_landed_state,
    "AutopilotRebooted": FlightCore._on_reboot,
    "StopRequest": FlightCore._on_stop,
}
