"""The safety supervisor's hooks in the flight core (sans-I/O; a mixin of
:class:`companion.flight.core.FlightCore`): check each command before it is sent
(companion/flight/supervisor.py), and on a trip send one last level setpoint, hand the vehicle
to PX4 (AUTO.LOITER, AUTO.LAND if refused) and take no more control; track ``max_tilt_deg``.
"""

from __future__ import annotations

import math
from typing import Any

from companion.flight.inputs import Action, NoteAction
from companion.flight.supervisor import Trip, tilt_rad
from companion.frames import rotation_from_q_wxyz
from companion.link import events as ev

ZERO3 = (0.0, 0.0, 0.0)


class SafetyMixin:
    """``_supervise``, ``_trip``, ``_safety_feed``; the supervisor lives in FlightCore.__init__."""

    def _supervise(self, t: float, o: Any, out: list[Action]) -> bool:
        """The supervisor on this step's command before it is sent; True when it tripped."""
        assert self._att is not None
        lim = self.cfg.limits.rate_max_rad_s
        cmd = tuple(min(max(x, -lim), lim) for x in o.omega_frd_rad_s) if lim > 0 \
            else o.omega_frd_rad_s  # as _send will transmit it
        trip = self.supervisor.check(t, rotation_from_q_wxyz(self._att.q_wxyz),
                                     self._att.omega_frd_rad_s, cmd,
                                     lim if lim > 0 else self.cfg.safety.saturation_rate_rad_s,
                                     o.e_p_m, self._att.time_boot_ms / 1000.0)
        if trip is None:
            return False
        self._trip(trip, t, out)
        return True

    def _trip(self, trip: Trip, t: float, out: list[Action]) -> None:
        """One last setpoint (zero rates stop the rotation, hover thrust), then AUTO.LOITER."""
        self.trip = trip
        out.append(NoteAction("safety", f"{trip.text}; zero body rates, then AUTO.LOITER "
                              "(DO_SET_MODE 1, 4, 3); no more setpoints"))
        v = self.cfg.vehicle
        hover_n = v.hover_thrust_norm * v.thrust_max_n if v.hover_thrust_norm > 0 \
            else v.nominal_mass_kg * v.gravity_m_s2
        self._send(t, ZERO3, hover_n, "safety", out)
        self._pending.clear()
        self.phase = "holding"
        out.extend(self._handover.start(t))

    def _safety_feed(self, event: Any, out: list[Action]) -> bool:
        """Largest tilt while in control; after a trip, every input goes to the handover."""
        if isinstance(event, ev.AttitudeQuaternion) and (
                self.phase in ("flying", "holding") or self._land_not_taken()):
            tilt = math.degrees(tilt_rad(rotation_from_q_wxyz(event.q_wxyz)))
            self.max_tilt_deg = tilt if self.max_tilt_deg is None else max(self.max_tilt_deg, tilt)
        if self.phase != "holding":
            return False
        if isinstance(event, (ev.AttitudeQuaternion, ev.LocalPosition)):
            self._clock(event.time_boot_ms)
        elif isinstance(event, ev.ModeChanged):
            self.mode = event.mode
            out.append(NoteAction("mode", f"mode {event.previous} -> {event.mode}"))
        elif isinstance(event, ev.ArmedChanged):
            self.armed = event.armed
        actions, end = self._handover.feed(event, self._t_s)
        out.extend(actions)
        if end is not None:
            self._finish(False, end, out)
        return True
