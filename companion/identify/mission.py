"""The identification flight: the flight core of ``companion run`` with excitations on top.

Sans-I/O like :class:`~companion.flight.core.FlightCore`, which it extends (every phase,
command, failsafe rule, the take-off reference and the landing are the core's): connect,
OFFBOARD, arm, climb to ``flight.takeoff_altitude_m`` over the take-off point; then, instead of
approaching a target, hold that point (a fixed reference) while the schedule of
:class:`ExcitationPlan` adds small, short inputs to the command sent, one axis at a time:

* on each body rate (roll, pitch, yaw), a "1-2-1" doublet: +A for T, -A for 2T, +A for T, whose
  attitude excursion is a triangle up to A T and back through -A T to zero, so the vehicle ends
  level with no net velocity (tilt A T: 0.5 rad/s x 0.25 s = 7.2 deg by default, plus what
  the hover law and the vehicle's delay add: 10-13 deg measured on PX4 SIH);
* on thrust the same pattern, in newtons: +-``thrust_fraction`` x m_o g;

with the hover held in between (``gap_s``), then AUTO.LAND.  Who holds it: by default the slow
cascade of companion/identify/hover.py (the vehicle's delay and lag are what is being learnt, and
the paper's controller does not hold a hover on a vehicle with PX4's delay before it knows
them); ``hover=None`` flies the paper's controller of the config instead.  The sum is what is
sent (and recorded in the tlog), so the fit (companion/identify/analyze.py) sees exactly the
command the vehicle got, the hover law's share included.  Safety: the excitations stop and the
vehicle lands if the tilt passes ``max_tilt_deg``.  The identification flight transmits at every
control step, so every edge of an excitation goes out when it is due.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from companion.config import Config, replace_section
from companion.flight.approach import approach_step, distance_m, start_approach
from companion.flight.core import ZERO3, FlightCore, FlightOptions
from companion.flight.inputs import Action, NoteAction, StepAction
from companion.frames import rotation_from_q_wxyz
from companion.identify.hover import HoverGains, HoverState, hover_step
from companion.link import events as ev

Vec3 = tuple[float, float, float]
AXES = ("roll", "pitch", "yaw", "thrust")


@dataclass(frozen=True, slots=True)
class Pulse:
    """One 1-2-1 doublet on one axis, starting ``start_s`` after the hover began."""

    axis: str  # roll | pitch | yaw | thrust
    start_s: float  # s
    half_s: float  # T: the first and last parts last T, the middle one 2 T, s
    amplitude: float  # rad/s for a rate; for thrust, a fraction of m_o g

    @property
    def end_s(self) -> float:
        return self.start_s + 4.0 * self.half_s

    def value(self, t_s: float) -> float:
        """The pulse's value at ``t_s`` (same clock as ``start_s``)."""
        x = (t_s - self.start_s) / self.half_s
        if x < 0.0 or x >= 4.0:
            return 0.0
        return self.amplitude if (x < 1.0 or x >= 3.0) else -self.amplitude


@dataclass(frozen=True, slots=True)
class ExcitationPlan:
    """The schedule: ``settle_s`` of plain hover, then per repeat and per axis one pulse per
    half-width of ``rate_half_s`` (roll, pitch), ``yaw_half_s`` and ``thrust_half_s``, each
    followed by ``gap_s`` of hover; ``tail_s`` of hover at the end."""

    rate_amplitude_rad_s: float = 0.5  # A of the roll and pitch doublets, rad/s
    yaw_amplitude_rad_s: float = 0.8  # A of the yaw doublets, rad/s
    thrust_fraction: float = 0.2  # A of the thrust doublets as a fraction of m_o g
    rate_half_s: tuple[float, ...] = (0.12, 0.25)  # T of the roll and pitch doublets, s
    yaw_half_s: tuple[float, ...] = (0.25, 0.5)  # T of the yaw doublets, s
    thrust_half_s: tuple[float, ...] = (0.15, 0.3)  # T of the thrust doublets, s
    settle_s: float = 3.0  # hover before the first pulse, s
    gap_s: float = 1.5  # hover after each pulse, s
    tail_s: float = 1.0  # hover after the last pulse, s
    repeats: int = 2  # times the whole sequence is flown
    max_tilt_deg: float = 25.0  # beyond this tilt the excitations stop and the vehicle lands, deg

    def __post_init__(self) -> None:
        if self.repeats < 1:
            raise ValueError(f"repeats must be >= 1, got {self.repeats}")
        amps = (self.rate_amplitude_rad_s, self.yaw_amplitude_rad_s, self.thrust_fraction)
        if not all(math.isfinite(a) and a >= 0.0 for a in amps):
            raise ValueError("excitation amplitudes must be finite and >= 0")
        if self.thrust_fraction > 0.5:
            raise ValueError(f"thrust_fraction {self.thrust_fraction} > 0.5 is not a small step")
        if not all(h > 0 for h in self.rate_half_s + self.yaw_half_s + self.thrust_half_s):
            raise ValueError("pulse half-widths must be > 0")

    def pulses(self) -> tuple[Pulse, ...]:
        out: list[Pulse] = []
        t = self.settle_s
        for _ in range(self.repeats):
            for axis, halves, amp in (
                ("roll", self.rate_half_s, self.rate_amplitude_rad_s),
                ("pitch", self.rate_half_s, self.rate_amplitude_rad_s),
                ("yaw", self.yaw_half_s, self.yaw_amplitude_rad_s),
                ("thrust", self.thrust_half_s, self.thrust_fraction),
            ):
                for half in halves:
                    out.append(Pulse(axis, t, half, amp))
                    t = out[-1].end_s + self.gap_s
        return tuple(out)

    @property
    def duration_s(self) -> float:
        """From the start of the hover to the end of the schedule, s."""
        ps = self.pulses()
        return (ps[-1].end_s + self.gap_s if ps else self.settle_s) + self.tail_s

    def value(self, t_s: float) -> tuple[Vec3, float]:
        """(body-rate addition FRD rad/s, thrust addition as a fraction of m_o g) at ``t_s``
        seconds after the hover began."""
        w = [0.0, 0.0, 0.0]
        f = 0.0
        for p in self.pulses():
            if p.start_s <= t_s < p.end_s:
                if p.axis == "thrust":
                    f += p.value(t_s)
                else:
                    w[AXES.index(p.axis)] += p.value(t_s)
        return (w[0], w[1], w[2]), f


def identification_config(cfg: Config) -> Config:
    """``cfg`` transmitting at every control step (periodic at 1 kHz, above any state rate):
    the identification must send each excitation edge when it is due, not at the next event."""
    return replace_section(cfg, "trigger", transmit="periodic", periodic_hz=1000.0)


def identification_options(plan: ExcitationPlan) -> FlightOptions:
    """Flight options for the identification: no target (builtin), a take-off timeout that
    leaves room for the whole schedule."""
    return FlightOptions(reference="builtin", duration_s=plan.duration_s, settle_s=0.0,
                         approach_timeout_s=60.0 + plan.duration_s)


class IdentifyCore(FlightCore):
    """FlightCore whose mission after the climb is: hover at the take-off point, excite, land.

    ``hover`` (default): the climb and the hover are flown by :mod:`companion.identify.hover`,
    a slow cascade with margin for an unknown delay and lag; None: by the paper's controller
    of ``cfg`` (the core's own ``_control``).  Either way the excitations are added to what is
    sent, and the schedule's clock starts once the vehicle itself is within ``settle_m`` of the
    take-off point and slower than ``settle_m_s``.
    """

    settle_m = 0.3  # m
    settle_m_s = 0.3  # m/s
    airborne_m = 0.2  # above the ground level at arming: in the air (the integral runs), m

    def __init__(self, cfg: Config, options: FlightOptions, plan: ExcitationPlan,
                 hover: HoverGains | None = HoverGains()) -> None:
        super().__init__(cfg, options)
        self.plan = plan
        self.hover = hover
        self._hover_state = HoverState()
        self._ground_z: float | None = None
        self._t_hover_s: float | None = None
        self.excitations_done = False
        self.excitations_aborted: str | None = None
        self.steps_excited = 0

    def _reference(self, t: float, target: Any, out: list[Action]) -> tuple[Vec3, Vec3, Vec3 | None]:
        if self.sub_phase == "climb":
            ref = super()._reference(t, target, out)
            if self.sub_phase == "approach":  # the core's climb is done: hover here instead
                self.sub_phase = "identify"
                out.append(NoteAction("phase", "holding the take-off point; excitations once "
                                      "the vehicle has settled there"))
            return ref
        assert self._app is not None and self._climb_goal is not None
        self._app = approach_step(self.ap, self._app, t, self._climb_goal, ZERO3)
        p_a, v_a = self._app.p_ned_m, self._app.v_ned_m_s
        return p_a, v_a, (v_a if self.ref._use_kf_velocity else None)

    def _control(self, e: ev.LocalPosition, t: float, target: Any, out: list[Action]) -> None:
        if self.hover is None:
            super()._control(e, t, target, out)
        else:
            self._control_hover(e, t, out)
        if self.phase != "flying" or self.sub_phase != "identify" or self._att is None:
            return
        r = rotation_from_q_wxyz(self._att.q_wxyz)
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, r[8]))))
        if self.excitations_aborted is None and tilt > self.plan.max_tilt_deg:
            self.excitations_aborted = (f"tilt {tilt:.1f} deg > {self.plan.max_tilt_deg:g} deg "
                                        "during the identification")
            out.append(NoteAction("warning", self.excitations_aborted + "; landing"))
            self._land("identification aborted", out)
            return
        if self._t_hover_s is None:
            assert self._climb_goal is not None
            v = e.v_ned_m_s
            if distance_m(e.p_ned_m, self._climb_goal) < self.settle_m and \
                    math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) < self.settle_m_s:
                self._t_hover_s = t
                out.append(NoteAction("phase", f"hovering at the take-off point; excitations "
                                      f"for {self.plan.duration_s:.1f} s"))
        elif t - self._t_hover_s >= self.plan.duration_s:
            self.excitations_done = True
            self._land("identification excitations done", out)

    def _control_hover(self, e: ev.LocalPosition, t: float, out: list[Action]) -> None:
        """One step of the hover law (climb, then hold), its command sent at every step."""
        if self._att is None or self.hover is None:
            return
        fl = self.cfg.flight
        p = e.p_ned_m
        if self._app is None:  # first step after arming: the reference starts here, at rest
            self._app = start_approach(t, p)
            self._climb_goal = (p[0], p[1], p[2] - fl.takeoff_altitude_m)
            self._ground_z = p[2]
            self.sub_phase = "climb"
        p_ref, v_ref, _ = self._reference(t, None, out)
        dt = 0.0 if self._t_ms is None else (e.time_boot_ms - self._t_ms) / 1000.0
        dt = min(max(dt, fl.dt_min_s), fl.dt_max_s) if self._t_ms is not None else 0.0
        self._t_ms = e.time_boot_ms
        assert self._ground_z is not None
        airborne = p[2] < self._ground_z - self.airborne_m
        v = self.cfg.vehicle
        r = rotation_from_q_wxyz(self._att.q_wxyz)
        self._hover_state, omega, thrust_n = hover_step(
            self.hover, self._hover_state, v.nominal_mass_kg, v.gravity_m_s2, p, e.v_ned_m_s, r,
            p_ref, v_ref, self.cfg.gains.yaw_ref_rad, dt, integrate=airborne)
        if not airborne and self.sub_phase == "climb":
            omega = ZERO3  # the ground holds the attitude: rates asked for there pile up
        self._send(t, omega, thrust_n, "periodic", out)
        out.append(StepAction(t, {
            "t_s": t, "dt_s": dt, "phase": self.sub_phase, "p_ned_m": p, "p_d_ned_m": p_ref,
            "v_d_ned_m_s": v_ref, "thrust_n": thrust_n, "omega_frd_rad_s": omega,
            "i_z_m_s2": self._hover_state.i_z_m_s2, "cause": "periodic",
        }))
        if self.sub_phase == "climb" and self._t_armed_s is not None and \
                t - self._t_armed_s > self.opt.approach_timeout_s:
            self._land(f"take-off not done within {self.opt.approach_timeout_s} s", out)

    def _send(self, t: float, omega: Vec3, thrust_n: float, cause: str, out: list[Action]) -> None:
        if self.phase == "flying" and self.sub_phase == "identify" and self._t_hover_s is not None \
                and self.excitations_aborted is None and cause != "safety":
            dw, frac = self.plan.value(t - self._t_hover_s)
            if dw != ZERO3 or frac != 0.0:
                self.steps_excited += 1
            v = self.cfg.vehicle
            omega = (omega[0] + dw[0], omega[1] + dw[1], omega[2] + dw[2])
            thrust_n = thrust_n + frac * v.nominal_mass_kg * v.gravity_m_s2
        super()._send(t, omega, thrust_n, cause, out)

    def _incomplete(self) -> str | None:
        """An identification needs no target: only an interruption makes it no success."""
        if self.interrupted and not self.excitations_done:
            return "interrupted before the excitations were done"
        return None

    def summary(self) -> dict[str, Any]:
        s = super().summary()
        s.update({"excitations_done": self.excitations_done,
                  "excitations_aborted": self.excitations_aborted,
                  "steps_excited": self.steps_excited,
                  "excitation_s": self.plan.duration_s,
                  "hover_law": "cascade" if self.hover is not None else "paper"})
        return s
