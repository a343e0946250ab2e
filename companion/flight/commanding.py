"""Commands of the flight core: submission, COMMAND_ACK and timeout handling, retries, and the
heartbeat that must confirm an accepted ACK, with what PX4's mode and armed state then mean for
the phase (a failsafe out of OFFBOARD; the disarm that ends a landing, or a flight; sans-I/O; a
mixin of :class:`companion.flight.core.FlightCore`).

"offboard" (DO_SET_MODE 1, 6), "arm", "land" (1, 4, 6) are submitted by name; a rejection is
reported with its MAV_RESULT name and retried ``attempts`` times ``retry_s`` apart; an ACCEPTED
ACK advances the phase at once (PX4's heartbeat, 1 Hz, confirms it within ``confirm_s``).
"""

from __future__ import annotations

from companion.flight.inputs import Action, CommandAction, NoteAction
from companion.link import events as ev


class CommandsMixin:
    """Command bookkeeping; the state (``_pending``, ...) lives in FlightCore.__init__."""

    def _on_ack(self, e: ev.CommandAck, out: list[Action]) -> None:
        name = {176: "mode", 400: "arm"}.get(e.command)
        if name is None:
            return
        if e.accepted:
            self._accepted(e, out)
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

    def _accepted(self, e: ev.CommandAck, out: list[Action]) -> None:
        """An ACCEPTED COMMAND_ACK moves on at once (PX4 has switched when it says so); the
        1 Hz heartbeat confirms it later (``_on_mode`` / ``_on_armed``, within ``confirm_s``)."""
        t = self._t_s or 0.0
        if e.command == 176 and self.phase == "offboard" and "offboard" in self._pending:
            self._pending.pop("offboard")
            self._unconfirmed["offboard"] = t + self.opt.confirm_s
            self._go("arming", out, "OFFBOARD accepted (COMMAND_ACK); arming")
            self._submit("arm", out)
        elif e.command == 400 and e.param1 == 1.0 and self.phase == "arming" \
                and "arm" in self._pending:
            # PX4 idles the motors for COM_SPOOLUP_TIME after arming: commands then have no
            # effect (measured: 20 N held 0.8 s without lift), so take-off starts after it
            self._pending.pop("arm")
            self.armed = True
            self._unconfirmed["arm"] = t + self.opt.confirm_s
            self._takeoff_at_s = t + self.opt.arm_idle_s
            out.append(NoteAction("phase", f"arm accepted (COMMAND_ACK); take-off after PX4's "
                                  f"{self.opt.arm_idle_s:g} s of motor idle (COM_SPOOLUP_TIME)"))
        elif e.command == 176 and self.phase == "landing":
            self._pending.pop("land", None)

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

    def _confirm_due(self, t: float, out: list[Action]) -> None:
        """An ACK-accepted OFFBOARD / arm no heartbeat has shown within ``confirm_s``: the
        autopilot contradicts its own ACK, so stop sending and leave the vehicle to it."""
        if self.phase not in ("arming", "flying"):
            self._unconfirmed.clear()
            return
        if self.phase == "arming" and self._takeoff_at_s is not None and t >= self._takeoff_at_s:
            self._t_armed_s = t
            self._go("flying", out, "armed; taking off")
        late = [n for n, due in self._unconfirmed.items() if t >= due]
        if late:
            what = {"offboard": f"in OFFBOARD (mode {self.mode})", "arm": "armed"}[late[0]]
            self._finish(False, f"{late[0]} accepted by COMMAND_ACK, but no heartbeat showed the "
                         f"vehicle {what} within {self.opt.confirm_s:g} s: setpoints stopped, "
                         "control stays with the autopilot", out)

    def _on_mode(self, e: ev.ModeChanged, out: list[Action]) -> None:
        self.mode = e.mode
        out.append(NoteAction("mode", f"mode {e.previous} -> {e.mode}"))
        previous = e.previous
        if "offboard" in self._unconfirmed and self.phase in ("arming", "flying"):
            if e.mode == "OFFBOARD":
                self._unconfirmed.pop("offboard")  # the heartbeat confirms the ACK
                return
            previous = "OFFBOARD"  # PX4 said it switched: any other mode now is a way out of it
        if e.mode == "OFFBOARD" and self.phase == "offboard":  # the heartbeat before any ACK
            self._pending.pop("offboard", None)
            self._go("arming", out, "in OFFBOARD; arming")
            self._submit("arm", out)
        elif e.mode == "AUTO.LAND" and self.phase == "landing":
            self._pending.pop("land", None)
        elif previous == "OFFBOARD" and self.phase == "landing":  # before our LAND took
            self.offboard_failsafes += 1
            out.append(NoteAction("warning", f"autopilot left OFFBOARD for {e.mode} while our "
                                  "AUTO.LAND was pending"))
        elif previous == "OFFBOARD" and self.phase in ("arming", "flying"):
            self.offboard_failsafes += 1
            self._finish(False, f"autopilot left OFFBOARD for {e.mode} (failsafe?): setpoints "
                         "stopped, control stays with the autopilot", out)

    def _on_armed(self, e: ev.ArmedChanged, out: list[Action]) -> None:
        self.armed = e.armed
        if e.armed and self.phase in ("arming", "flying") and "arm" in self._unconfirmed:
            self._unconfirmed.pop("arm")  # the heartbeat confirms the ACK
            if self.mode != "OFFBOARD":  # armed, yet the same heartbeat is in another mode
                self.offboard_failsafes += 1
                self._finish(False, f"armed, but the autopilot is in {self.mode}, not the "
                             "OFFBOARD its COMMAND_ACK accepted (failsafe?): setpoints stopped, "
                             "control stays with the autopilot", out)
        elif e.armed and self.phase == "arming" and self._takeoff_at_s is None:  # heartbeat first
            self._pending.pop("arm", None)
            self._t_armed_s = self._t_s
            self._go("flying", out, "armed; taking off")
        elif not e.armed and self.phase == "landing":
            self.landed = True
            short = self._incomplete()
            self._finish(short is None, "landed and disarmed" + (f", but {short}" if short else ""),
                         out)
        elif not e.armed and self.phase == "flying":
            self._finish(False, "disarmed in flight by the autopilot", out)
