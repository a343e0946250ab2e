"""Sans-I/O PX4 offboard session: heartbeats, streams, commands, modes, setpoints.

Shaped like h11 / websockets: the driver feeds datagrams with ``receive_datagram(data,
now_s)``, calls ``tick(now_s)`` periodically, drains ``events()`` and
``datagrams_to_send()``. The session never opens a socket, reads a clock or awaits, so
tests drive it with literal bytes and simulated time, and replay runs the same code.

PX4 specifics handled here: HEARTBEAT at 1 Hz as MAV_TYPE_ONBOARD_CONTROLLER from
MAV_COMP_ID_ONBOARD_COMPUTER; streams requested with MAV_CMD_SET_MESSAGE_INTERVAL;
COMMAND_LONG retried until a final COMMAND_ACK; DO_SET_MODE with unshifted
main/sub mode; SET_ATTITUDE_TARGET with type_mask 128 (ATTITUDE_IGNORE, thrust used);
reboot detection from time_boot_ms; and the rule that nothing non-finite leaves.
PX4's habits: streams the flight never reads are switched off (``SessionConfig.streams_off``,
SET_MESSAGE_INTERVAL -1), and the second, identical COMMAND_ACK PX4 sends for a DO_SET_MODE is
dropped quietly (counted in ``duplicate_acks``, not as an ``unexpected_ack``).

Driving it (the app does this; ``link`` is a ``companion.io.udp.UdpLink``)::

    session = OffboardSession(SessionConfig(target_sysid=2))
    while flying:
        dgram = await link.recv()                      # or a timeout -> None
        now = loop.time()
        result = session.receive_datagram(dgram.data, now)
        if result.from_autopilot:
            link.set_peer(dgram.addr)                  # garbage never redirects
        session.tick(now)
        for event in session.events():                 # LocalPosition, CommandAck, ...
            ...                                        # controller step on samples
        session.send_attitude_target(omega_frd_rad_s, thrust_norm, "trigger", now)
        for out in session.datagrams_to_send():
            link.send(out.data)                        # + recorder.record_frame(...)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from companion.link import events as ev
from companion.link import px4
from companion.link import telemetry as tm
from companion.link.codec import MavlinkCodec, dialect
from companion.link.commands import Commander, command_name
from companion.link.geo import LocalTangentPlane
from companion.link.session_config import (
    FAST_STREAMS,
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_STATE_ACTIVE,
    MAV_TYPE_ONBOARD_CONTROLLER,
    OutgoingDatagram,
    ReceiveResult,
    SessionConfig,
)
from companion.link.session_inbound import InboundMixin
from companion.link.setpoint import attitude_target_message, check_setpoint
from companion.link.timesync import TimesyncEstimator, TimesyncParams
from companion.link.vehicle_state import VehicleState

__all__ = ["OffboardSession", "OutgoingDatagram", "ReceiveResult", "SessionConfig"]

class OffboardSession(InboundMixin):
    """The companion's side of a PX4 MAVLink link (see module docstring)."""

    def __init__(self, config: SessionConfig | None = None) -> None:
        self.config = cfg = config if config is not None else SessionConfig()
        self._ap_sysid: int | None = cfg.autopilot_sysid
        own_sysid = cfg.own_sysid or cfg.autopilot_sysid or 1
        self.codec = MavlinkCodec(own_sysid, cfg.own_compid)
        self._events: list[ev.Event] = []
        self._outbox: list[OutgoingDatagram] = []
        self._now_s: float | None = None
        self._t0_s: float | None = None
        self._next_heartbeat_s: float | None = None
        self._last_autopilot_hb_s: float | None = None
        self._heartbeat_gap = False  # heartbeats overdue while the state stream flows
        self._connected = False
        self._heard_once = False
        self.vehicle = VehicleState()  # mode, armed, landed state, home, local plane
        self._clock = tm.SampleClock(cfg.reboot_threshold_ms)
        self._reboot_latched = False
        self._commands = Commander(
            cfg.autopilot_sysid or 0, cfg.autopilot_compid, cfg.command_retry_s,
            cfg.command_attempts, cfg.command_in_progress_timeout_s, cfg.duplicate_ack_window_s,
        )
        self._streams_requested_s: float | None = None
        self._stream_seen_s: dict[int, float] = {}
        self._setpoint_stream_start_s: float | None = None
        self._last_setpoint_s: float | None = None
        self._counts: dict[str, int] = {}
        self._warn_pending: dict[str, int] = {}
        self._warn_last_s: dict[str, float] = {}
        self.setpoints_sent = 0
        # TIMESYNC: clock offset, RTT, telemetry delay (companion/link/timesync.py)
        self.timesync = TimesyncEstimator(TimesyncParams(period_s=cfg.timesync_period_s))
        self._next_timesync_s: float | None = None
        self.duplicate_acks = 0  # repeats of a final COMMAND_ACK, dropped (PX4 sends two per mode)

    # ================================================================ driver API
    def receive_datagram(self, data: bytes, now_s: float) -> ReceiveResult:
        """Decode one datagram and turn its frames into events; never raises on bad input."""
        self._advance(now_s)
        result = self.codec.decode(data)
        for kind in result.errors:
            self._reject(kind, counted_by_codec=True)
        sources = {self._dispatch_safely(frame, now_s) for frame in result.frames}
        self._flush_warnings(now_s)
        return ReceiveResult(
            result.frames, result.errors, "autopilot" in sources, "target" in sources
        )

    def tick(self, now_s: float) -> None:
        """Run timers: heartbeat, link loss, command retries, stream checks, warnings."""
        self._advance(now_s)
        cfg = self.config
        due = self._next_heartbeat_s
        if due is None or now_s >= due:
            self._send_heartbeat()
            # keep the 1 Hz grid despite coarse ticks; restart it after a long stall
            base = due if due is not None and now_s - due < cfg.heartbeat_period_s else now_s
            self._next_heartbeat_s = base + cfg.heartbeat_period_s
        if (
            self._connected
            and self._last_autopilot_hb_s is not None
            and now_s - self._last_autopilot_hb_s > cfg.heartbeat_timeout_s
        ):
            if now_s - self._last_state_s() < cfg.heartbeat_timeout_s:
                # heartbeats lost on a lossy link (1 Hz: three in a row) while the autopilot's
                # 100 Hz state stream still arrives: not a loss.  Declaring one would stop the
                # setpoints and cause the very failsafe it fears; counted once per gap.
                if not self._heartbeat_gap:
                    self._heartbeat_gap = True
                    self._reject("heartbeat_gap")
            else:
                self._connected = False
                self._events.append(ev.AutopilotLost(now_s - self._last_autopilot_hb_s))
        self._command_results(self._commands.tick(now_s))
        self._timesync_due(now_s)
        self._check_streams(now_s)
        self._flush_warnings(now_s)

    def events(self) -> list[ev.Event]:
        """Events since the last call, oldest first."""
        out, self._events = self._events, []
        return out

    def datagrams_to_send(self) -> list[OutgoingDatagram]:
        """Frames to transmit since the last call, in order (one frame per datagram)."""
        out, self._outbox = self._outbox, []
        return out

    # ================================================================ app API
    def arm(self, now_s: float | None = None) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 1 (supersedes a pending arm/disarm)."""
        self._command(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), now_s)

    def disarm(self, now_s: float | None = None, *, force: bool = False) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 0 (param2 = 21196 forces it in flight)."""
        self._command(MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 21196.0 if force else 0.0), now_s)

    def set_mode_offboard(self, now_s: float | None = None) -> None:
        """DO_SET_MODE (1, 6, 0). PX4 accepts it only while setpoints stream already."""
        self._command(MAV_CMD_DO_SET_MODE, px4.do_set_mode_params(px4.MAIN_OFFBOARD), now_s)

    def set_mode_land(self, now_s: float | None = None) -> None:
        """DO_SET_MODE (1, 4, 6): AUTO.LAND."""
        params = px4.do_set_mode_params(px4.MAIN_AUTO, px4.SUB_AUTO_LAND)
        self._command(MAV_CMD_DO_SET_MODE, params, now_s)

    def set_mode_hold(self, now_s: float | None = None) -> None:
        """DO_SET_MODE (1, 4, 3): AUTO.LOITER (PX4's Hold)."""
        params = px4.do_set_mode_params(px4.MAIN_AUTO, px4.SUB_AUTO_LOITER)
        self._command(MAV_CMD_DO_SET_MODE, params, now_s)

    def request_autopilot_version(self, now_s: float | None = None) -> None:
        """MAV_CMD_REQUEST_MESSAGE (148): the autopilot answers AUTOPILOT_VERSION (an
        :class:`~companion.link.events.AutopilotVersion` event)."""
        self._command(MAV_CMD_REQUEST_MESSAGE,
                      (float(dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION),), now_s)

    def send_attitude_target(
        self,
        omega_frd_rad_s: Sequence[float],
        thrust_norm: float,
        cause: str,
        now_s: float | None = None,
    ) -> bool:
        """Queue SET_ATTITUDE_TARGET (body rates FRD in rad/s, thrust in [0, 1]).

        Returns False and counts the reason, sending nothing, if any value is
        non-finite, thrust is outside [0, 1], a rate exceeds ``max_rate_rad_s``, no
        autopilot was ever heard, or a reboot has not been acknowledged.
        """
        now = self._advance(now_s)
        checked = check_setpoint(omega_frd_rad_s, thrust_norm, self.config.max_rate_rad_s)
        if isinstance(checked, str):
            return self._refuse(checked)
        if not self._heard_once:
            return self._refuse("setpoint_no_autopilot")
        if self._reboot_latched:
            return self._refuse("setpoint_after_reboot")
        cfg = self.config
        rates, thrust = checked
        msg = attitude_target_message(
            self._time_boot_ms(now), self._ap_sysid or 0, cfg.autopilot_compid, rates, thrust
        )
        self._emit(msg, cause)
        if self._last_setpoint_s is None or now - self._last_setpoint_s > cfg.setpoint_gap_s:
            self._setpoint_stream_start_s = now
        self._last_setpoint_s = now
        self.setpoints_sent += 1
        return True

    def offboard_entry_ready(self, now_s: float, min_stream_s: float = 1.0) -> bool:
        """True once setpoints have streamed without a gap for ``min_stream_s`` (PX4 rule)."""
        if self._setpoint_stream_start_s is None or self._last_setpoint_s is None:
            return False
        if now_s - self._last_setpoint_s > self.config.setpoint_gap_s:
            return False
        return now_s - self._setpoint_stream_start_s >= min_stream_s

    def acknowledge_reboot(self) -> None:
        """Allow setpoints again after an AutopilotRebooted event (an explicit app decision)."""
        self._reboot_latched = False

    # ================================================================ status
    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def autopilot_sysid(self) -> int | None:
        """The autopilot's system id (None until adopted when configured as None)."""
        return self._ap_sysid

    @property
    def armed(self) -> bool | None:
        return self.vehicle.armed

    @property
    def mode(self) -> str | None:
        return self.vehicle.mode

    @property
    def landed_state(self) -> int | None:
        return self.vehicle.landed_state

    @property
    def reboot_latched(self) -> bool:
        return self._reboot_latched

    @property
    def local_plane(self) -> LocalTangentPlane | None:
        """Tangent plane of the vehicle's local NED origin, once known."""
        return self.vehicle.plane

    def pending_commands(self, command: int) -> int:
        return self._commands.pending(command)

    @property
    def counters(self) -> dict[str, int]:
        """Every rejection so far by kind: codec kinds plus session kinds (a copy)."""
        out = {k: v for k, v in self.codec.bad_counts.items() if v}
        out.update(self._counts)
        return out

    # ================================================================ internals
    def _advance(self, now_s: float | None) -> float:
        if now_s is None:
            now_s = self._now_s if self._now_s is not None else 0.0
        if self._t0_s is None:
            self._t0_s = now_s
        if self._now_s is None or now_s > self._now_s:
            self._now_s = now_s
        return now_s

    def _time_boot_ms(self, now_s: float) -> int:
        t0 = self._t0_s if self._t0_s is not None else now_s
        return int(max(0.0, now_s - t0) * 1000.0) & 0xFFFFFFFF

    def _emit(self, msg: Any, cause: str) -> None:
        frame = self.codec.encode(msg)
        self._outbox.append(OutgoingDatagram(frame, int(msg.get_msgId()), cause))

    def _refuse(self, kind: str) -> bool:
        self._reject(kind)
        return False

    def _reject(self, kind: str, *, counted_by_codec: bool = False) -> None:
        """Count a rejection (unless the codec already did) and schedule its warning."""
        if not counted_by_codec:
            self._counts[kind] = self._counts.get(kind, 0) + 1
        self._warn_pending[kind] = self._warn_pending.get(kind, 0) + 1

    def _last_state_s(self) -> float:
        """When the newest LOCAL_POSITION_NED or ATTITUDE_QUATERNION of the autopilot arrived."""
        return max((self._stream_seen_s.get(m, -math.inf) for m in FAST_STREAMS), default=-math.inf)

    def _flush_warnings(self, now_s: float) -> None:
        period = self.config.warning_period_s
        for kind in list(self._warn_pending):
            last = self._warn_last_s.get(kind)
            if last is None or now_s - last >= period:
                count = self._warn_pending.pop(kind)
                self._warn_last_s[kind] = now_s
                self._events.append(ev.LinkWarning(kind, count, f"{count} x {kind}"))

    def _send_heartbeat(self) -> None:
        msg = dialect.MAVLink_heartbeat_message(
            MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE, 3
        )
        self._emit(msg, "heartbeat")

    def _timesync_due(self, now_s: float) -> None:
        """TIMESYNC request (tc1 = 0, ts1 = our time in ns) every ``timesync_period_s``."""
        period = self.config.timesync_period_s
        if not self._connected or period <= 0:
            return
        if self._next_timesync_s is None or now_s >= self._next_timesync_s:
            ts1 = self.timesync.request(now_s)
            self._emit(dialect.MAVLink_timesync_message(0, ts1), "timesync")
            self._next_timesync_s = now_s + period

    def _command(self, command: int, params: Sequence[float], now_s: float | None) -> None:
        now = self._advance(now_s)
        replace = command != MAV_CMD_SET_MESSAGE_INTERVAL  # stream requests queue up
        for msg in self._commands.submit(command, params, now, replace=replace):
            self._emit(msg, f"command:{command_name(command)}")

    def _command_results(self, result: tuple[list[ev.Event], list[Any]]) -> None:
        events, msgs = result
        self._events += events
        for msg in msgs:
            self._emit(msg, f"command:{command_name(int(msg.command))}")

    def _request_streams(self, now_s: float) -> None:
        """The wanted streams first (the flight waits for them), then the unused ones off."""
        self._commands.cancel(MAV_CMD_SET_MESSAGE_INTERVAL)
        requests = list(self.config.streams_us)
        listed = {m for m, _ in requests}
        requests += [(m, -1) for m in self.config.streams_off if m not in listed]
        for msgid, interval_us in requests:
            self._command(MAV_CMD_SET_MESSAGE_INTERVAL, (float(msgid), float(interval_us)), now_s)
        self._streams_requested_s = now_s

    def _check_streams(self, now_s: float) -> None:
        if not self._connected or self._streams_requested_s is None:
            return
        if self._commands.pending(MAV_CMD_SET_MESSAGE_INTERVAL):
            return
        silence = self.config.stream_silence_s
        if now_s - self._streams_requested_s < silence:
            return
        wanted = {m for m, _ in self.config.streams_us}
        for msgid in FAST_STREAMS:
            if msgid in wanted and now_s - self._stream_seen_s.get(msgid, -math.inf) > silence:
                self._reject("stream_missing")
                self._request_streams(now_s)
                return
