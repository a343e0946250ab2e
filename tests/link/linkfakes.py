"""Literal-frame helpers for the link tests: a fake PX4 that only encodes bytes."""

from __future__ import annotations

from typing import Any

from companion.link.codec import MavlinkCodec, dialect
from companion.link.px4 import encode_custom_mode
from companion.link.session import OffboardSession, SessionConfig

d = dialect


class FakePx4:
    """Encodes what a PX4 at sysid/compid would send; decodes what the companion sent."""

    def __init__(self, sysid: int = 1, compid: int = 1) -> None:
        self.codec = MavlinkCodec(sysid, compid)
        self.rx = MavlinkCodec(250, 250)

    def frame(self, msg: Any) -> bytes:
        return self.codec.encode(msg)

    def heartbeat(self, main: int = 4, sub: int = 3, armed: bool = False) -> bytes:
        base = 1 | (128 if armed else 0)
        return self.frame(d.MAVLink_heartbeat_message(2, 12, base, encode_custom_mode(main, sub), 4, 3))

    def ack(self, command: int, result: int = 0, target_system: int = 1, target_component: int = 191) -> bytes:
        return self.frame(d.MAVLink_command_ack_message(command, result, 0, 0, target_system, target_component))

    def local_position(self, t_ms: int, p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0)) -> bytes:
        return self.frame(d.MAVLink_local_position_ned_message(t_ms, *p, *v))

    def attitude(self, t_ms: int, q=(1.0, 0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)) -> bytes:
        return self.frame(d.MAVLink_attitude_quaternion_message(t_ms, *q, *w))

    def decode_sent(self, session: OffboardSession) -> list[Any]:
        """Drain the session's outbox and return the decoded messages."""
        msgs = []
        for out in session.datagrams_to_send():
            result = self.rx.decode(out.data)
            assert not result.errors, result.errors
            assert len(result.frames) == 1
            msgs.append(result.frames[0].msg)
        return msgs


def connected_session(config: SessionConfig | None = None) -> tuple[OffboardSession, FakePx4]:
    """A session that has heard one PX4 heartbeat and had all stream requests acked."""
    session = OffboardSession(config)
    px4 = FakePx4()
    session.tick(0.0)
    session.receive_datagram(px4.heartbeat(), 0.01)
    while session.pending_commands(511):  # the wanted streams, then the unused ones off
        session.receive_datagram(px4.ack(511), 0.02)
    session.events()
    session.datagrams_to_send()
    return session, px4


def of_type(events: list[Any], cls: type) -> list[Any]:
    return [e for e in events if isinstance(e, cls)]
