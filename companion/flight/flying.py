"""The flying part of the flight core: take-off spool-up, the reference per sub-phase, and one
controller step per state sample (sans-I/O; a mixin of :class:`companion.flight.core.FlightCore`).

Per LOCAL_POSITION_NED while flying (autopilot time ``t``):

* ``spoolup`` (companion/flight/takeoff.py): level rates and a thrust ramp until the vehicle has
  risen off the ground; then ``climb`` starts at the vehicle, with its velocity;
* ``climb`` -> ``approach`` -> ``track``: the reference (approach.py, then the target's,
  reference.py); the measurement is predicted over the vehicle's loop delay when a predictor is
  configured (companion/core/predictor.py); one step of the paper's controller
  (companion/core/controller.py); the safety supervisor sees the command before it is sent; the
  setpoint goes out only when the trigger (36) or the keep-alive says so.
"""

from __future__ import annotations

import math
from typing import Any

from companion.core import predictor as pr
from companion.core.controller import Measurement, init_state, step
from companion.core.fuzzy import theta_norm
from companion.flight.approach import approach_step, distance_m, start_approach, switch_goal
from companion.flight.inputs import Action, NoteAction, StepAction
from companion.flight.takeoff import SpoolUp, hover_thrust_n
from companion.frames import rotation_from_q_wxyz
from companion.link import events as ev

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


class FlyingMixin:
    """``_control`` and what it needs; the state lives in FlightCore.__init__."""

    def _control(self, e: ev.LocalPosition, t: float, target: Any, out: list[Action]) -> None:
        if self._att is None:
            return
        fl = self.cfg.flight
        p = e.p_ned_m
        if self._app is None:  # first step after arming: spool up from here
            self._app = start_approach(t, p)
            self._climb_goal = (p[0], p[1], p[2] - fl.takeoff_altitude_m)
            self.sub_phase = "spoolup"
            v = self.cfg.vehicle
            self._spool = SpoolUp(
                hover_thrust_n(v.hover_thrust_norm, v.thrust_max_n, v.nominal_mass_kg,
                               v.gravity_m_s2),
                self.cfg.limits.thrust_max_n or v.thrust_max_n, t, p[2])
        if self.sub_phase == "spoolup":
            if not self._spool_step(e, t, out):
                return
        p_ref, v_ref, v_ctl = self._reference(t, target, out)
        r = rotation_from_q_wxyz(self._att.q_wxyz)
        a_ref = target.a_ned_m_s2 if (self.sub_phase == "track" and target is not None) \
            else ZERO3
        m = Measurement(p, e.v_ned_m_s, r, p_ref, v_ctl, a_ref_ned_m_s2=a_ref)
        if self.pp is not None and self.bridge_hz > 0.0:  # from the newest sample, however old
            # ATTITUDE_QUATERNION is a stream of its own, with its own stamp: the predictor
            # carries the attitude to the position's (predictor.attitude_at_sample)
            sample = pr.Sample(p, e.v_ned_m_s, r, e.time_boot_ms / 1000.0,
                               self._att.omega_frd_rad_s, self._att.time_boot_ms / 1000.0)
            m, self._bridge, self._pst = pr.bridged_measurement(
                self.pp, self._bridge, self._pst, sample, m, v_ref, t, self._force_hat,
                self.cfg.predictor.blend_tau_s)
        elif self.pp is not None:  # act on the state the command will meet: t + delay
            self._pst = pr.advance(self.pp, self._pst, t)
            m = pr.predicted_measurement(self.pp, self._pst, m, v_ref, a_ref, self._force_hat)
        if self._ctl is None:
            self._ctl = init_state(self.cp, m, t, self._d_hat0)
            dt = 0.0
        elif self.bridge_hz > 0.0:
            dt = min(max(t - (self._t_ctl_s if self._t_ctl_s is not None else t), fl.dt_min_s),
                     fl.dt_max_s)
        else:
            dt = (e.time_boot_ms - (self._t_ms or e.time_boot_ms)) / 1000.0
            dt = min(max(dt, fl.dt_min_s), fl.dt_max_s)
        self._t_ms = e.time_boot_ms
        self._t_ctl_s = t
        self._ctl, o = step(self.cp, self._ctl, m, dt)
        self._force_hat = (o.d_hat_n[0] + o.varpi_theta_n[0], o.d_hat_n[1] + o.varpi_theta_n[1],
                           o.d_hat_n[2] + o.varpi_theta_n[2])
        if self._supervise(t, o, out):
            return
        cause = o.cause if o.transmit else ""
        if not cause and self._last_tx_s is not None and \
                (t - self._last_tx_s >= self.cfg.trigger.max_silence_s - 1e-9
                 or self.delivery.keepalive_due(t)):  # sooner on a lossy link (delivery.py)
            cause = "keepalive"  # autopilot-time guard; the controller's clock is clamped
        if cause:
            self._send(t, o.omega_frd_rad_s, o.thrust_n, cause, out)
        elif self._last_sent is not None and self.delivery.due(t):  # no echo: lost (delivery.py)
            cause = "resend"
            self.delivery.resent()
            self._send(t, self._last_sent[0], self._last_sent[1], cause, out)
        tracking = self.sub_phase == "track" and self.phase == "flying"  # not while landing
        ep_norm = math.sqrt(o.e_p_m[0] ** 2 + o.e_p_m[1] ** 2 + o.e_p_m[2] ** 2)
        if tracking and self._t_track_s is not None:
            self.metrics.add(t - self._t_track_s, ep_norm, bool(cause))
        out.append(StepAction(t, {
            "t_s": t, "dt_s": dt, "phase": self.sub_phase, "p_ned_m": p, "p_d_ned_m": p_ref,
            "v_d_ned_m_s": v_ref, "p_d_dot_hat_m_s": o.p_ref_dot_hat_m_s, "e_p_m": o.e_p_m,
            "e_v_m_s": o.e_v_m_s, "thrust_n": o.thrust_n, "thrust_cmd_n": o.thrust_cmd_n,
            "omega_frd_rad_s": o.omega_frd_rad_s, "omega_hat_rad_s": o.omega_hat_rad_s,
            "p_pred_ned_m": m.p_ned_m if self.pp is not None else None,
            "v_pred_ned_m_s": m.v_ned_m_s if self.pp is not None else None,
            "r3_pred": (m.r_body_to_ned[2], m.r_body_to_ned[5], m.r_body_to_ned[8])
            if self.pp is not None else None,
            "horizon_s": self.pp.horizon_s if self.pp is not None else None,
            "theta_norm": theta_norm(self._ctl.theta), "d_hat_n": o.d_hat_n,
            "varpi_theta_n": o.varpi_theta_n,
            "trigger_value": o.trigger_value, "cause": cause,
            "p_target_ned_m": target.p_ned_m if target is not None else None,
            "v_target_ned_m_s": target.v_ned_m_s if target is not None else None,
        }))
        if self.phase != "flying":  # landing asked for already (core._land_not_taken)
            return
        if tracking and self._t_track_s is not None and t - self._t_track_s >= self.opt.duration_s:
            self._land(f"{self.opt.duration_s:g} s of tracking done", out)
        elif not tracking and self._t_armed_s is not None and \
                t - self._t_armed_s > self.opt.approach_timeout_s:
            self._land(f"approach did not meet the target within {self.opt.approach_timeout_s} s", out)

    def _spool_step(self, e: ev.LocalPosition, t: float, out: list[Action]) -> bool:
        """Spool-up before lift-off (companion/flight/takeoff.py); True once airborne."""
        sp = self._spool
        assert sp is not None
        if sp.airborne(e.p_ned_m[2]):
            p = e.p_ned_m
            self.sub_phase = "climb"
            # the reference starts at the vehicle, with its velocity: no e_v step at hand-over
            self._app = start_approach(t, p, e.v_ned_m_s)
            self._d_hat0 = (0.0, 0.0, sp.hover_n - self.cp.m_o_kg * self.cp.g_m_s2)
            self._force_hat = self._d_hat0  # the predictor's first prediction uses it too
            self._ctl = None
            out.append(NoteAction("phase", f"lift-off at {sp.thrust_n(t):.1f} N; climbing"))
            return True
        self._spool_send(t, out)
        out.append(StepAction(t, {"t_s": t, "phase": "spoolup", "p_ned_m": e.p_ned_m,
                                  "thrust_n": self._last_sent_thrust_n}))
        return False

    def _spool_send(self, t: float, out: list[Action]) -> None:
        """The ramp's thrust, streamed as the entry setpoints are (every ``entry_period_s``):
        on the ground PX4 still leaves OFFBOARD 1 s after the last setpoint *arrived*, and a
        sparser ramp (one setpoint per 0.5 N step, ~4.5 per second) lost all of them to one
        burst of sik57600_lossy (benchmarks/link_error_budget.py, 2 flights of 24)."""
        sp = self._spool
        assert sp is not None
        last = self._last_tx_s
        if self._last_sent_thrust_n is None or last is None or \
                t - last >= self.opt.entry_period_s - 1e-9:
            self._send(t, ZERO3, sp.thrust_n(t), "spoolup", out)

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
                self._app = switch_goal(self._app, keep_goal_velocity=True)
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
