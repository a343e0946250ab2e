"""What the offboard session does with each frame it receives (companion/link/session.py).

Routing first: which system a frame is from (the autopilot, adopted from its first heartbeat;
the target; anyone else, counted), and a handler's bug costs the frame, not the flight.  Then
one handler per message: it turns the frame into events (companion/link/telemetry.py), updates
the vehicle's state, the command tracker or the TIMESYNC estimator, and rejects what does not
fit (counted, never raised).  ``OffboardSession`` owns the state; this mixin only holds the
receive side, so the session's own file keeps the protocol: heartbeats, streams, commands, sends.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

from companion.link import events as ev
from companion.link import telemetry as tm
from companion.link.codec import DecodedFrame
from companion.link.session_config import (
    MAV_AUTOPILOT_INVALID,
    MAV_TYPE_GCS,
    MAV_TYPE_ONBOARD_CONTROLLER,
)


class InboundMixin:
    """The routing and the ``_on_*`` handlers of :class:`~companion.link.session.OffboardSession`."""

    _events: list[Any]
    config: Any
    codec: Any
    vehicle: Any
    timesync: Any

    def _on_heartbeat(self, msg: Any, now_s: float) -> None:
        cfg = self.config
        if not self._connected:
            self._connected = True
            self._heard_once = True
            self._events.append(ev.AutopilotConnected(self._ap_sysid or 0, cfg.autopilot_compid))
            self._request_streams(now_s)
        self._last_autopilot_hb_s = now_s
        self._heartbeat_gap = False
        hb = tm.heartbeat_event(msg, self._ap_sysid or 0, cfg.autopilot_compid)
        self._events.append(hb)
        self._events.extend(self.vehicle.on_heartbeat(hb))

    def _on_local_position(self, msg: Any, now_s: float) -> None:
        self._reboot_check(int(msg.time_boot_ms))
        order = ("local_position", int(msg.time_boot_ms))
        n = len(self._events)
        self._accept("local_position", order, lambda: tm.local_position_event(msg))
        if len(self._events) > n:  # a new sample: how old is it (timesync.py)?
            self.timesync.on_telemetry(int(msg.time_boot_ms), now_s)

    def _on_attitude(self, msg: Any, now_s: float) -> None:
        self._reboot_check(int(msg.time_boot_ms))
        order = ("attitude", int(msg.time_boot_ms))
        self._accept("attitude", order, lambda: tm.attitude_event(msg))

    def _on_command_ack(self, msg: Any, now_s: float) -> None:
        command, result = int(msg.command), int(msg.result)
        tsys, tcomp = int(msg.target_system), int(msg.target_component)
        if tsys not in (0, self.codec.src_system) or tcomp not in (0, self.codec.src_component):
            self._counts["ack_for_other"] = self._counts.get("ack_for_other", 0) + 1
            return
        if not self._commands.expects(command):
            if self._commands.is_duplicate(command, result, now_s):
                self.duplicate_acks += 1  # PX4's second ACK of one DO_SET_MODE: not an error
            else:
                self._reject("unexpected_ack")
        else:
            self._command_results(self._commands.on_ack(command, result, now_s))

    def _on_extended_sys_state(self, msg: Any, now_s: float) -> None:
        self._events.extend(self.vehicle.on_extended_sys_state(msg))

    def _on_gps_origin(self, msg: Any, now_s: float) -> None:
        self._vehicle_update(self.vehicle.on_gps_origin, msg, "invalid_gps_origin")

    def _on_home(self, msg: Any, now_s: float) -> None:
        self._vehicle_update(self.vehicle.on_home, msg, "invalid_home_position")

    def _on_autopilot_version(self, msg: Any, now_s: float) -> None:
        self._events.append(ev.AutopilotVersion(int(msg.uid), int(msg.flight_sw_version)))

    def _on_timesync(self, msg: Any, now_s: float) -> None:
        """PX4's answer (tc1 = its boot time in ns); its own requests (tc1 = 0) are not ours."""
        if int(msg.tc1) == 0:
            return
        sample = self.timesync.on_reply(int(msg.tc1), int(msg.ts1), now_s)
        if sample is None:
            self._reject("timesync_unmatched")
            return
        ts = self.timesync
        rtt_med = ts.rtt_recent_s if ts.rtt_recent_s is not None else sample.rtt_s
        self._events.append(ev.LinkTiming(
            sample.rtt_s, rtt_med, rtt_med * ts.clock_rate, ts.offset_s, ts.clock_rate,
            ts.delay_recent_s, sample.used, ts.uplink_recent_s))

    def _on_attitude_target(self, msg: Any, now_s: float) -> None:
        self._accept("attitude_target", None, lambda: ev.AttitudeTargetEcho(
            int(msg.time_boot_ms), (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate),
            msg.thrust))

    def _on_target(self, frame: DecodedFrame, now_s: float) -> None:
        msg, sysid = frame.msg, frame.sysid
        if frame.name == "FOLLOW_TARGET":
            plane = self.vehicle.plane
            stamp_ms = int(msg.timestamp)  # 0: no sender time, nothing to order by
            order = (f"target:{sysid}:ft", stamp_ms) if stamp_ms else None
            self._accept(
                "target", order, lambda: tm.follow_target_report(msg, sysid, now_s, plane)
            )
        else:
            order = (f"target:{sysid}:lpn", int(msg.time_boot_ms))
            self._accept("target", order, lambda: tm.local_target_report(msg, sysid, now_s))

    # ---------------------------------------------------------------- routing
    def _dispatch_safely(self, frame: DecodedFrame, now_s: float) -> str | None:
        """A bug tripped by one odd frame must cost that frame, not the flight."""
        try:
            return self._dispatch(frame, now_s)
        except Exception:  # noqa: BLE001 - counted and warned like any bad input
            self._reject("handler_error")
            return None

    def _dispatch(self, frame: DecodedFrame, now_s: float) -> str | None:
        """Route one frame; return "autopilot", "target" or None (counted, ignored)."""
        cfg = self.config
        if self._ap_sysid is None and self._is_autopilot_heartbeat(frame):
            self._adopt_autopilot(frame.sysid)
        if frame.sysid == self._ap_sysid and frame.compid == cfg.autopilot_compid:
            self._stream_seen_s[frame.msgid] = now_s
            handler = _AUTOPILOT_HANDLERS.get(frame.name)
            if handler is not None:
                handler(self, frame.msg, now_s)
            return "autopilot"
        if cfg.target_sysid is not None and frame.sysid == cfg.target_sysid:
            if frame.name in ("FOLLOW_TARGET", "LOCAL_POSITION_NED"):
                self._on_target(frame, now_s)
            return "target"
        if frame.name == "FOLLOW_TARGET":
            self._reject("foreign_follow_target")
        elif frame.sysid == self._ap_sysid:
            self._counts["other_component"] = self._counts.get("other_component", 0) + 1
        else:
            self._reject("foreign_sysid")
        return None

    def _is_autopilot_heartbeat(self, frame: DecodedFrame) -> bool:
        msg = frame.msg
        return (
            frame.name == "HEARTBEAT"
            and frame.compid == self.config.autopilot_compid
            and frame.sysid != self.config.target_sysid
            and int(msg.autopilot) != MAV_AUTOPILOT_INVALID
            and int(msg.type) not in (MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER)
        )

    def _adopt_autopilot(self, sysid: int) -> None:
        """``autopilot_sysid = None``: the first autopilot heard is ours (and our sysid)."""
        self._ap_sysid = sysid
        self._commands.target_system = sysid
        if self.config.own_sysid is None:
            self.codec.src_system = sysid

    def _reboot_check(self, time_boot_ms: int) -> None:
        before = self._clock.observe_boot(time_boot_ms)
        if before is not None:
            self._events.append(ev.AutopilotRebooted(before, time_boot_ms))
            self._reboot_latched = True
            if self._commands.queues:  # never re-arm / re-enter OFFBOARD by a stale retry
                self._reject("commands_cancelled_by_reboot")
            self._commands.clear()
            self.timesync.reset()  # the autopilot's clock started over
            self._request_streams(self._now_s or 0.0)

    def _accept(self, kind: str, order: tuple[str, int] | None, make: Callable[[], ev.Event]) -> None:
        """Emit ``make()`` if the sample is new (per ``order = (stream, time_ms)``) and valid.

        Rejections are counted as the ordering kind or ``invalid_<kind>``.
        """
        if order is not None:
            rejection = self._clock.order(*order)
            if rejection is not None:
                self._reject(rejection)
                return
        try:
            event = make()
        except (ValueError, TypeError, OverflowError):
            self._reject(f"invalid_{kind}")
            return
        self._events.append(event)

    def _vehicle_update(self, update: Callable[[Any], list[ev.Event]], msg: Any, bad: str) -> None:
        try:
            self._events.extend(update(msg))
        except ValueError:
            self._reject(bad)


_AUTOPILOT_HANDLERS: Mapping[str, Callable[[InboundMixin, Any, float], None]] = MappingProxyType(
    {
        "HEARTBEAT": InboundMixin._on_heartbeat,
        "LOCAL_POSITION_NED": InboundMixin._on_local_position,
        "ATTITUDE_QUATERNION": InboundMixin._on_attitude,
        "COMMAND_ACK": InboundMixin._on_command_ack,
        "EXTENDED_SYS_STATE": InboundMixin._on_extended_sys_state,
        "GPS_GLOBAL_ORIGIN": InboundMixin._on_gps_origin,
        "HOME_POSITION": InboundMixin._on_home,
        "AUTOPILOT_VERSION": InboundMixin._on_autopilot_version,
        "TIMESYNC": InboundMixin._on_timesync,
        "ATTITUDE_TARGET": InboundMixin._on_attitude_target,
    }
)
