"""The safety supervisor of ``companion run`` (issue 12, item 4): pure, sans-I/O, time passed in.

Why: the paper's controller assumes body rates are applied at once; on a vehicle with delay and
lag (PX4 + SIH: ~48 ms + 60-100 ms) a gain that is fine on the mock can saturate the rates and
flip the vehicle (177 deg was measured).  No configuration, however bad, may tilt the vehicle past
45 deg while the companion is in control.  So, once per control step and *before* the step's
setpoint is sent, :meth:`Supervisor.check` looks at

* ``tilt``: the angle between the body z axis and NED down, acos(R_33), now;
* ``tilt_predicted``: the tilt the vehicle reaches if it is sent zero body rates now.  For a rate
  loop with pure delay d and first-order lag tau, the rotation still to come is exactly
  tau w(t) + int_{t-d}^{t} w_cmd, i.e. w L + int_{t-d}^{t} (w_cmd - w) with L = d + tau (+ the
  estimate's own delay).  The next check comes a control step dt later, so the supervisor trips
  when this, a step ahead, would pass the limit: tilt + w (L + dt) + max(0, int_{t-d}^{t+dt}
  (w_cmd - w)), this step's command held for dt; or, when the vehicle's own tilt acceleration
  a says more is in its pipe than the commands explain, a tau d instead of the integral,
  each as a tilt rate d(tilt)/dt = (R_32 p - R_31 q) / sin(tilt) (from R_dot = R S(Omega),
  R body FRD -> NED).  The command about to be sent counts as in the pipe (tripping now means
  it is never sent).  Tripping when this reaches the limit stops the vehicle short of it;
* ``rate_command``: a commanded body rate beyond what the vehicle's rate loop can follow (PX4
  does not clamp offboard body rates: it saturates its actuators and keeps rotating for longer
  than the delay + lag above allow for; measured on PX4 SIH: 4 rad/s grew to 6.2 rad/s and
  took 40 deg more to stop);
* ``rate_saturation``: the fraction of the control steps of the last window whose command had a
  body rate at the rate limit;
* ``tracking_error``: ||e_p|| (14);
* ``divergence``: the peak ||e_p|| of the newer half of a window against the peak of its older
  half (an amplitude growth; a linear ramp from zero grows at most 2x between two full halves),
  counted only from an older peak of at least ``divergence_min_m`` (growing from rest, as after
  lift-off, any transient looks exponential at first);
* ``non_finite``: e_p or the command not finite (the controller has broken down).

It returns None or one :class:`Trip`, once: after a trip it returns None for ever.  What the
flight core does next (one last safe setpoint, AUTO.LOITER, AUTO.LAND if holding is refused) is
:class:`Handover`, also pure: fed the session's events after the trip, it returns the commands
and, at the end, why the run ended.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

from companion.config import SafetyConfig
from companion.flight.inputs import CommandAction, NoteAction
from companion.link import events as ev

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]
SATURATED = 0.999  # |rate| >= this x the limit counts as saturated (the clamp is exact)


class Trip(NamedTuple):
    """Why the supervisor took control away: a reason key, the value and the limit it passed."""

    reason: str  # non_finite | rate_command | tilt | tilt_predicted | rate_saturation
    #              | tracking_error | divergence
    value: float  # in the unit of the limit (deg, fraction, m, ratio)
    limit: float
    t_s: float  # autopilot time of the control step, s
    detail: str  # the one-line explanation, without the "safety: " prefix

    @property
    def text(self) -> str:
        return f"safety: {self.detail}"


def tilt_rad(r: Mat3) -> float:
    """Angle between the body z axis and NED down, rad: acos(R_33) (R row-major, body -> NED)."""
    return math.acos(min(1.0, max(-1.0, r[8])))


def tilt_rate_rad_s(r: Mat3, omega_frd_rad_s: Vec3) -> float:
    """d(tilt)/dt for body rates omega, rad/s (> 0: tilting further).

    The body z axis in NED is R e3, so d/dt R_33 = R_31 q - R_32 p and
    d(tilt)/dt = (R_32 p - R_31 q) / sin(tilt), where |(R_31, R_32)| = sin(tilt).  Level (sin(tilt)
    ~ 0) the direction is undefined: the bound |(p, q)| is returned.
    """
    p, q = omega_frd_rad_s[0], omega_frd_rad_s[1]
    s = math.hypot(r[6], r[7])
    if s < 1e-6:
        return math.hypot(p, q)
    return (r[7] * p - r[6] * q) / s


def _finite(v: tuple[float, ...]) -> bool:
    return all(math.isfinite(x) for x in v)


class Supervisor:
    """Trip detection; ``check`` once per control step (see the module docstring)."""

    def __init__(self, cfg: SafetyConfig, lookahead_s: float | None = None,
                 delay_s: float | None = None) -> None:
        self.cfg = cfg
        self.lookahead_s = cfg.lookahead_s if lookahead_s is None else lookahead_s  # L, s
        self.delay_s = cfg.delay_s if delay_s is None else delay_s  # d, s
        self.tripped: Trip | None = None
        self._cmds: deque[tuple[float, Vec3]] = deque()  # (t_s, command) of the last delay_s
        self._t_last: float | None = None
        self._omega_last: Vec3 | None = None  # measured body rates of the last sample, rad/s
        self._omega_t_last: float | None = None  # that sample's own time, s
        self._accel_rad_s2 = 0.0  # tilt acceleration between the last two samples, rad/s^2
        self._sat: deque[tuple[float, bool]] = deque()  # (t_s, saturated) over the window
        self._n_sat = 0
        self._t_first: float | None = None  # first step seen, s
        self._half = cfg.divergence_window_s / 2.0
        self._bucket: int | None = None  # index of the current half window
        self._peak = 0.0  # peak ||e_p|| in the current half window
        self._prev_peak: float | None = None  # in the previous, complete half window

    def check(self, t_s: float, r_body_to_ned: Mat3, omega_frd_rad_s: Vec3,
              omega_cmd_frd_rad_s: Vec3, rate_limit_rad_s: float, e_p_m: Vec3,
              sample_t_s: float | None = None) -> Trip | None:
        """One control step: measured attitude and rates, the command about to be sent.

        ``omega_cmd_frd_rad_s``: as it will be transmitted (clamped); ``rate_limit_rad_s``: the
        limit a saturated command sits at (> 0).  ``sample_t_s``: the measured rates' own time
        (their sample's stamp), when steps run between samples (the predictor's bridge): the
        angular acceleration is then taken between two samples over their own interval, not
        over a control step (a 20 Hz sample's change over a 10 ms step reads 5x too large) and
        held until the next one; None: every step is a new sample.  Returns the trip of this
        step, or None (and None on every call after a trip).
        """
        if self.tripped is not None:
            return None
        trip = self._check(t_s, r_body_to_ned, omega_frd_rad_s, omega_cmd_frd_rad_s,
                           rate_limit_rad_s, e_p_m, t_s if sample_t_s is None else sample_t_s)
        self.tripped = trip
        return trip

    def _check(self, t: float, r: Mat3, omega: Vec3, cmd: Vec3, lim: float,
               e_p: Vec3, t_sample: float) -> Trip | None:
        c = self.cfg
        if self._t_first is None:
            self._t_first = t
        if not (_finite(e_p) and _finite(cmd)):
            return Trip("non_finite", math.nan, 0.0, t, "controller output not finite "
                        f"(e_p {e_p}, rates {cmd})")
        w_max = max(abs(cmd[0]), abs(cmd[1]), abs(cmd[2]))
        if w_max > c.max_command_rad_s:
            return Trip("rate_command", w_max, c.max_command_rad_s, t,
                        f"commanded body rate {w_max:.1f} rad/s > {c.max_command_rad_s:g} rad/s "
                        "(beyond what the vehicle's rate loop follows)")
        tilt = tilt_rad(r)
        tilt_deg = math.degrees(tilt)
        if tilt_deg > c.max_tilt_deg:
            return Trip("tilt", tilt_deg, c.max_tilt_deg, t,
                        f"tilt {tilt_deg:.1f} deg > {c.max_tilt_deg:g} deg")
        rate = tilt_rate_rad_s(r, omega)
        dt = t - self._t_last if self._t_last is not None else 0.0
        excess = self._pipeline_excess(t, dt, r, cmd, rate)
        # what the vehicle is doing says what is in its pipe, whatever was commanded (a rate
        # loop in saturation does not follow the commands linearly): an angular acceleration a
        # (tilting further) means w_cmd(t - d) - w ~ a tau, held over the delay d
        prev, t_prev = self._omega_last, self._omega_t_last
        if t_prev is None or t_sample > t_prev:  # a new sample (or the first)
            span = t_sample - t_prev if t_prev is not None else 0.0
            if prev is not None and span > 0.0:
                self._accel_rad_s2 = tilt_rate_rad_s(r, ((omega[0] - prev[0]) / span,
                                                         (omega[1] - prev[1]) / span, 0.0))
            self._omega_last, self._omega_t_last = omega, t_sample
        if prev is not None:
            tau = max(self.lookahead_s - self.delay_s, 0.0)
            excess = max(excess, max(self._accel_rad_s2, 0.0) * tau * self.delay_s)
        # + dt: the next check comes a step later; by then the vehicle has moved on
        pred_deg = math.degrees(tilt + max(rate, 0.0) * (self.lookahead_s + dt) + excess)
        if pred_deg > c.predicted_tilt_deg:
            return Trip("tilt_predicted", pred_deg, c.predicted_tilt_deg, t,
                        f"predicted tilt {pred_deg:.1f} deg > {c.predicted_tilt_deg:g} deg "
                        f"(tilt {tilt_deg:.1f} deg, tilting at {rate:.2f} rad/s for "
                        f"{self.lookahead_s:g} s, commands {math.degrees(excess):.1f} deg ahead)")
        trip = self._saturation(t, cmd, lim)
        if trip is not None:
            return trip
        e = math.sqrt(e_p[0] ** 2 + e_p[1] ** 2 + e_p[2] ** 2)
        if e > c.max_error_m:
            return Trip("tracking_error", e, c.max_error_m, t,
                        f"tracking error {e:.2f} m > {c.max_error_m:g} m")
        return self._divergence(t, e)

    def _pipeline_excess(self, t: float, dt: float, r: Mat3, cmd: Vec3, rate: float) -> float:
        """int of (commanded - measured) tilt rate over [t - d, t + dt), >= 0, rad.

        If this step's command is sent, the commands of [t + dt - d, t + dt) are in the pipe at
        the next check (each held until the next; this one for a step like the last); and the
        one applied now, sent at t - d, moves the rate over that step by about
        (w_cmd(t - d) - w) dt / tau, which the lag turns into (w_cmd(t - d) - w) dt of tilt.
        """
        self._t_last = t
        self._cmds.append((t, cmd))
        end = t + dt
        start = t - self.delay_s
        while len(self._cmds) > 1 and self._cmds[1][0] <= start:
            self._cmds.popleft()
        excess = 0.0
        n = len(self._cmds)
        for i, (ti, ci) in enumerate(self._cmds):
            t_next = self._cmds[i + 1][0] if i + 1 < n else end
            dur = t_next - max(ti, start)
            if dur > 0.0:
                excess += (tilt_rate_rad_s(r, ci) - rate) * dur
        return max(excess, 0.0)

    def _saturation(self, t: float, cmd: Vec3, lim: float) -> Trip | None:
        c = self.cfg
        sat = lim > 0 and max(abs(cmd[0]), abs(cmd[1]), abs(cmd[2])) >= SATURATED * lim
        self._sat.append((t, sat))
        self._n_sat += sat
        while self._sat and self._sat[0][0] <= t - c.saturation_window_s:
            self._n_sat -= self._sat.popleft()[1]
        assert self._t_first is not None
        if t - self._t_first < c.saturation_window_s - 1e-9:  # the window is not full yet
            return None
        frac = self._n_sat / len(self._sat)
        if frac > c.saturation_fraction:
            return Trip("rate_saturation", frac, c.saturation_fraction, t,
                        f"body rates at the {lim:g} rad/s limit in {100 * frac:.0f} % of the "
                        f"last {c.saturation_window_s:g} s > {100 * c.saturation_fraction:g} %")
        return None

    def _divergence(self, t: float, e: float) -> Trip | None:
        c = self.cfg
        bucket = math.floor(t / self._half)
        if bucket != self._bucket:
            assert self._t_first is not None
            complete = self._bucket is not None and bucket == self._bucket + 1 and \
                self._t_first <= self._bucket * self._half + 1e-9
            self._prev_peak = self._peak if complete else None
            self._bucket, self._peak = bucket, 0.0
        self._peak = max(self._peak, e)
        prev = self._prev_peak
        if prev is not None and prev >= c.divergence_min_m and \
                self._peak > c.divergence_ratio * prev:
            ratio = self._peak / prev
            return Trip("divergence", ratio, c.divergence_ratio, t,
                        f"tracking error diverging: peak {self._peak:.2f} m, x{ratio:.1f} within "
                        f"{self._half:g} s > x{c.divergence_ratio:g}")
        return None


class Handover:
    """After a trip: AUTO.LOITER (hold), AUTO.LAND if holding is refused; pure, time passed in.

    :meth:`start` returns the hold command.  :meth:`feed` takes the session's events (and the
    autopilot time of the newest state sample) and returns ``(actions, end)``: ``end`` is None
    while waiting, else the sentence that ends the run.  The mode is taken from PX4's ACCEPTED
    COMMAND_ACK (PX4 answers DO_SET_MODE once it has switched) or its heartbeat, whichever comes
    first.  Holding counts as refused when DO_SET_MODE is rejected or unanswered, or neither
    says AUTO.LOITER within ``hold_timeout_s``.  Once the autopilot has taken over, the run
    still watches ``watch_s`` of autopilot time (the rotation already commanded plays out over
    the vehicle's delay + lag, and the largest tilt must include it) before it ends.
    """

    def __init__(self, hold_timeout_s: float, land_timeout_s: float, watch_s: float = 0.0) -> None:
        self.hold_timeout_s = hold_timeout_s
        self.land_timeout_s = land_timeout_s
        self.watch_s = watch_s
        self.stage = "idle"  # idle -> hold [-> land] -> watch
        self._deadline_s = math.inf
        self._t_s = 0.0  # newest autopilot time seen, s
        self._end = ""  # why the run ends, once the autopilot has taken over

    def start(self, t_s: float) -> list[CommandAction | NoteAction]:
        self.stage = "hold"
        self._t_s = t_s
        self._deadline_s = t_s + self.hold_timeout_s
        return [CommandAction("hold")]

    def feed(self, event: object, t_s: float | None) -> tuple[list[CommandAction | NoteAction],
                                                             str | None]:
        out: list[CommandAction | NoteAction] = []
        if t_s is not None:
            self._t_s = max(self._t_s, t_s)
        if self.stage == "watch":
            gone = isinstance(event, (ev.AutopilotLost, ev.AutopilotRebooted)) or \
                type(event).__name__ == "StopRequest"
            return out, (self._end if gone or self._t_s >= self._deadline_s else None)
        if isinstance(event, ev.ModeChanged):
            if self.stage == "hold" and event.mode == "AUTO.LOITER":
                return out, self._taken("the autopilot holds (AUTO.LOITER)")
            if event.mode == "AUTO.LAND":
                return out, self._taken("the autopilot lands (AUTO.LAND)")
            if event.mode != "OFFBOARD":
                return out, self._taken(f"the autopilot switched to {event.mode}")
        elif isinstance(event, (ev.CommandAck, ev.CommandTimeout)) and event.command == 176:
            accepted = isinstance(event, ev.CommandAck) and event.accepted
            if accepted:  # PX4 acknowledges DO_SET_MODE once it has switched
                return out, self._taken("the autopilot holds (AUTO.LOITER)" if self.stage == "hold"
                                        else "the autopilot lands (AUTO.LAND)")
            why = (f"{event.result_name}" if isinstance(event, ev.CommandAck)
                   else f"no COMMAND_ACK after {event.attempts} tries")
            if self.stage == "hold":
                return self._land(f"AUTO.LOITER refused ({why})"), None
            return out, f"AUTO.LAND refused too ({why}); vehicle left to the autopilot"
        elif isinstance(event, ev.ArmedChanged) and not event.armed:
            return out, "the autopilot disarmed"
        elif isinstance(event, ev.AutopilotLost):
            return out, f"autopilot lost for {event.silence_s:.1f} s"
        elif isinstance(event, ev.AutopilotRebooted):
            return out, "the autopilot rebooted"
        elif type(event).__name__ == "StopRequest":
            return out, "stopped while handing over"
        if self._t_s > self._deadline_s:
            if self.stage == "hold":
                return self._land(f"no AUTO.LOITER within {self.hold_timeout_s:g} s"), None
            return out, (f"no AUTO.LAND within {self.land_timeout_s:g} s; vehicle left to the "
                         "autopilot")
        return out, None

    def _taken(self, why: str) -> str | None:
        """The autopilot has taken over: end now, or after watching ``watch_s``."""
        if self.watch_s <= 0.0:
            return why
        self.stage, self._end, self._deadline_s = "watch", why, self._t_s + self.watch_s
        return None

    def _land(self, why: str) -> list[CommandAction | NoteAction]:
        self.stage = "land"
        self._deadline_s = self._t_s + self.land_timeout_s
        return [NoteAction("warning", f"{why}: AUTO.LAND (DO_SET_MODE 1, 4, 6)"),
                CommandAction("land")]
