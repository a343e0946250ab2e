"""The reference the controller tracks in flight: target reports -> p_d (+ offset), p_d_dot.

Three sources (``--reference``): the target's FOLLOW_TARGET reports, its LOCAL_POSITION_NED, or
``builtin`` (the paper's (40) computed on the autopilot's clock, one sample per control step).
Reports go through the reference conditioner (``companion.core.conditioning``) or, with
``conditioning.kind = "none"``, the newest raw report is held (the paper's observer (20) then
estimates p_d_dot inside the controller).

Report times are mapped onto the autopilot's clock (time_boot_ms, s): a sender timestamp within
``same_clock_tolerance_s`` of the autopilot's time at reception is taken as already on that clock
(a simulator's target, or a target synchronised by TIMESYNC); otherwise the offset
``autopilot time at reception - sender time`` is estimated as its running minimum (the least
delayed report); a report without sender time is stamped with the autopilot time at reception.
"Autopilot time at reception" is the newest state sample's time_boot_ms: inputs only, no clock.
"""

from __future__ import annotations

from typing import NamedTuple

from companion.config import Config
from companion.core.conditioning import (
    ConditionerParams,
    ConditionerState,
    add_report,
    initial_conditioner,
    reference_at,
)
from companion.link.events import TargetReport
from companion.sim.reference import paper_reference

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


class TargetRef(NamedTuple):
    """The target's reference at one control instant (offset included)."""

    p_ned_m: Vec3
    v_ned_m_s: Vec3  # best estimate (conditioner, or report differences when raw)
    v_for_controller: Vec3 | None  # Measurement.v_ref_ned_m_s: None lets (20) estimate it
    a_ned_m_s2: Vec3 = ZERO3  # the conditioner's acceleration (for extrapolating over a delay)


class ReferenceTracker:
    """Holds the conditioner (or the raw held report) and the report clock mapping."""

    def __init__(self, cfg: Config, kp: ConditionerParams | None, source: str,
                 same_clock_tolerance_s: float = 1.0) -> None:
        self._cfg = cfg
        self._kp = kp
        self._source = source
        self._use_kf_velocity = kp is not None and cfg.conditioning.velocity_source == "conditioner"
        self._offset = cfg.flight.reference_offset_ned_m
        self._tol_s = same_clock_tolerance_s
        self._cond: ConditionerState = initial_conditioner()
        self._clock_offset_s: float | None = None
        self._raw: tuple[float, Vec3] | None = None  # newest raw report (t, p)
        self._raw_prev: tuple[float, Vec3] | None = None
        self.reports_used = 0
        self.reports_ignored = 0

    @property
    def velocity_to_controller(self) -> bool:
        """True when p_d_dot goes to the controller (conditioner), False: observer (20)."""
        return self._use_kf_velocity

    @property
    def has_reports(self) -> bool:
        return self._raw is not None

    def wants(self, report: TargetReport) -> bool:
        if self._source == "builtin":
            return False
        want = "LOCAL_POSITION_NED" if self._source == "local-position" else "FOLLOW_TARGET"
        return report.source == want

    def map_time(self, report: TargetReport, ap_now_s: float | None) -> float:
        """The report's time on the autopilot clock (see module docstring)."""
        if ap_now_s is None:
            return report.time_s if report.time_source == "sender" else 0.0
        if report.time_source != "sender":
            return ap_now_s
        offset = ap_now_s - report.time_s
        if abs(offset) <= self._tol_s and self._clock_offset_s is None:
            return report.time_s
        if self._clock_offset_s is None or offset < self._clock_offset_s:
            self._clock_offset_s = offset
        return report.time_s + self._clock_offset_s

    def add(self, report: TargetReport, ap_now_s: float | None) -> bool:
        """Take one report; False if it is not used (wrong source, no local position yet)."""
        if not self.wants(report) or report.p_ned_m is None:
            self.reports_ignored += 1
            return False
        self._add_sample(self.map_time(report, ap_now_s), report.p_ned_m)
        return True

    def _add_sample(self, t_s: float, p_ned_m: Vec3) -> None:
        p = (p_ned_m[0] + self._offset[0], p_ned_m[1] + self._offset[1],
             p_ned_m[2] + self._offset[2])
        if self._raw is not None and t_s <= self._raw[0]:
            self.reports_ignored += 1  # late / duplicate: the conditioner would drop it too
            return
        self._raw_prev, self._raw = self._raw, (t_s, p)
        self.reports_used += 1
        if self._kp is not None:
            self._cond = add_report(self._kp, self._cond, t_s, p)

    def at(self, t_s: float) -> TargetRef | None:
        """The reference at autopilot time ``t_s``; None before the first report."""
        if self._source == "builtin":
            self._add_sample(t_s, paper_reference(self._cfg.reference, t_s))
        if self._raw is None:
            return None
        if self._kp is not None:
            self._cond, p, v = reference_at(self._kp, self._cond, t_s)
            return TargetRef(p, v, v if self._use_kf_velocity else None, self._cond.a_s)
        p = self._raw[1]
        v = ZERO3
        if self._raw_prev is not None:
            dt = self._raw[0] - self._raw_prev[0]
            if dt > 0.0:
                v = tuple((self._raw[1][i] - self._raw_prev[1][i]) / dt for i in range(3))  # type: ignore[assignment]
        return TargetRef(p, v, None)
