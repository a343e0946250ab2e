"""Gates of the flight core before arming, and what counts as success (sans-I/O; a mixin of
:class:`companion.flight.core.FlightCore`; issue 14 items 4 and 8).

* phase ``target``: nothing is armed before the target has reported; after
  ``flight.target_timeout_s`` of autopilot time (from the first state sample) the run ends,
  not armed, not ok.  ``--reference builtin`` needs no target.
* ``FlightOptions.mock_only`` (``companion run`` without ``--config``: the config is the mock's
  vehicle): the autopilot must say it is the built-in mock in its AUTOPILOT_VERSION (uid
  b"MOCK"); asked on connect and again every ``version_retry_s`` (0.5 s); another uid, or none within
  ``version_timeout_s``, ends the run before arming with :attr:`refused`, one line.
* success: a flight that landed is ``ok`` only when it tracked and was not interrupted.
"""

from __future__ import annotations

from companion.flight.inputs import Action, CommandAction, NoteAction
from companion.link import events as ev

MOCK_UID = int.from_bytes(b"MOCK", "big")  # AUTOPILOT_VERSION.uid of sitl_mock


class GatesMixin:
    """The state (``_target_wait_s``, ``autopilot_uid``, ...) lives in FlightCore.__init__."""

    def _report_kind(self) -> str:
        what = "LOCAL_POSITION_NED" if self.opt.reference == "local-position" else "FOLLOW_TARGET"
        return f"{what} (system {self.cfg.flight.target_sysid})"

    def _on_version(self, e: ev.AutopilotVersion, out: list[Action]) -> None:
        self.autopilot_uid = e.uid

    def _not_the_mock(self, t: float, out: list[Action]) -> bool:
        """``mock_only``: True while waiting for AUTOPILOT_VERSION, or (ending the run) when
        it does not come or does not say mock: the default config is the mock's vehicle."""
        if self.autopilot_uid == MOCK_UID:
            return False
        if self.autopilot_uid is None and \
                t - (self._target_wait_s or t) < self.opt.version_timeout_s - 1e-9:
            if self._version_asked_s is None:
                self._version_asked_s = t
            elif t - self._version_asked_s >= self.opt.version_retry_s - 1e-9:
                self._version_asked_s = t  # the answer (or the request) may have been lost
                out.append(CommandAction("version"))
            return True
        seen = (f"no AUTOPILOT_VERSION within {self.opt.version_timeout_s:g} s"
                if self.autopilot_uid is None else f"AUTOPILOT_VERSION uid {self.autopilot_uid:#x}")
        self.refused = (f"no --config, and the autopilot is not the built-in mock ({seen}); the "
                        "default config is the mock's vehicle: pass --config FILE (e.g. "
                        "configs/px4_sitl.toml, or a config with your `companion identify` profile)")
        self._finish(False, self.refused, out)
        return True

    def _wait_for_target(self, t: float, out: list[Action]) -> None:
        """Phase ``target``: entry once the target has reported, the end after the timeout."""
        if self.opt.mock_only and self._not_the_mock(t, out):
            return
        if self.opt.reference == "builtin" or self.ref.has_reports:
            if self._waiting_for_link_clock(t, out):
                return
            self._entry_start_s = t
            self._go("entry", out, f"streaming entry setpoints for {self.cfg.flight.entry_stream_s} s")
        elif t - (self._target_wait_s or t) >= self.cfg.flight.target_timeout_s - 1e-9:
            self._finish(False, f"no target reports ({self._report_kind()}) within "
                         f"{self.cfg.flight.target_timeout_s:g} s: not arming", out)

    def _waiting_for_link_clock(self, t: float, out: list[Action]) -> bool:
        """With [predictor] link_delay = "uplink" the flight runs on the TIMESYNC clock: wait
        for it to converge (the predictor's horizon is the uplink's delay from then on), at
        most ``flight.link_sync_timeout_s``; then fly over the round trip, and say so."""
        if self.cfg.predictor.link_delay != "uplink" or self._link_synced:
            return False
        waited = t - (self._target_wait_s or t)
        timeout = self.cfg.flight.link_sync_timeout_s
        if waited >= timeout - 1e-9:
            if not self._link_sync_gave_up:
                self._link_sync_gave_up = True
                out.append(NoteAction("warning", f"TIMESYNC did not converge within {timeout:g} s: "
                                      "predicting over the round trip instead"))
            return False
        if not self._link_sync_noted:
            self._link_sync_noted = True
            out.append(NoteAction("phase", f"waiting up to {timeout:g} s for the link's clock "
                                  "(TIMESYNC) before arming"))
        return True

    def _incomplete(self) -> str | None:
        """Why a flight that landed is no success (None: it is one).  A subclass with another
        mission (companion/identify/mission.py) says what its own success is."""
        if self.interrupted:
            return "interrupted before the mission was done"
        if self._t_track_s is None:
            return "it never tracked the target"
        return None
