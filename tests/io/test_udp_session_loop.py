"""A driver loop over real UDP on 127.0.0.1: fake PX4 <-> UdpLink <-> session -> recorder.

Shows the intended wiring (the app does the same with the real controller) and checks
behaviour, not speed: connection, stream requests, acks, setpoints and the tlog.
"""

from __future__ import annotations

import asyncio
import os
import socket
from pathlib import Path

from companion.flightlog.recorder import open_recorder
from companion.io.udp import open_udp
from companion.link import events as ev
from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d
from companion.link.px4 import encode_custom_mode
from companion.link.session import OffboardSession
from companion.link.session_config import SessionConfig


async def _fake_px4(sock: socket.socket, companion: tuple[str, int], stop: asyncio.Event) -> list:
    """Heartbeat at 10 Hz, LOCAL_POSITION_NED at 50 Hz, ACK every command; collect what arrives."""
    codec, rx = MavlinkCodec(1, 1), MavlinkCodec(250, 250)
    received: list = []
    t_ms = 0
    while not stop.is_set():
        t_ms += 20
        out = [codec.encode(d.MAVLink_local_position_ned_message(t_ms, 0, 0, -1, 0, 0, 0))]
        if t_ms % 100 == 0:
            hb = d.MAVLink_heartbeat_message(2, 12, 1, encode_custom_mode(4, 3), 4, 3)
            out.append(codec.encode(hb))
        sock.sendto(b"".join(out), companion)
        try:
            while True:
                data = sock.recv(2048)
                for frame in rx.decode(data).frames:
                    received.append(frame.msg)
                    if frame.name == "COMMAND_LONG":
                        ack = d.MAVLink_command_ack_message(frame.msg.command, 0, 0, 0, 1, 191)
                        sock.sendto(codec.encode(ack), companion)
        except BlockingIOError:
            pass
        await asyncio.sleep(0.02)
    return received


async def _companion(link, session: OffboardSession, recorder, until_s: float) -> list:
    loop = asyncio.get_running_loop()
    events: list = []
    while loop.time() < until_s:
        try:
            dgram = await asyncio.wait_for(link.recv(), 0.02)
        except TimeoutError:
            dgram = None
        now = loop.time()
        if dgram is not None:
            result = session.receive_datagram(dgram.data, now)
            for frame in result.frames:
                recorder.record_frame(frame.frame, "rx")
            if result.from_autopilot:
                link.set_peer(dgram.addr)
        session.tick(now)
        for event in session.events():
            events.append(event)
            if isinstance(event, ev.LocalPosition):
                session.send_attitude_target((0.0, 0.0, 0.0), 0.5, "trigger", now)
        for out in session.datagrams_to_send():
            if link.send(out.data):
                recorder.record_frame(out.data, "tx", cause=out.cause)
    return events


def test_driver_loop_over_loopback(tmp_path: Path) -> None:
    async def run() -> tuple[list, list]:
        link = await open_udp("udpin:127.0.0.1:0")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        stop = asyncio.Event()
        session = OffboardSession()
        recorder = open_recorder(tmp_path / "loop.tlog")
        loop = asyncio.get_running_loop()
        px4_task = asyncio.create_task(_fake_px4(sock, link.local_address, stop))
        try:
            events = await _companion(link, session, recorder, loop.time() + 1.5)
        finally:
            stop.set()
            received = await px4_task
            sock.close()
            link.close()
            recorder.close()
        return events, received

    events, received = asyncio.run(run())
    assert any(isinstance(e, ev.AutopilotConnected) for e in events)
    acks = [e for e in events if isinstance(e, ev.CommandAck)]
    cfg = SessionConfig()  # every stream request (wanted ones, then the unused ones off) is ACKed
    assert len(acks) == len(cfg.streams_us) + len(cfg.streams_off)
    assert all(a.accepted for a in acks)
    assert any(isinstance(e, ev.LocalPosition) for e in events)
    types = {m.get_type() for m in received}
    assert {"HEARTBEAT", "COMMAND_LONG", "SET_ATTITUDE_TARGET"} <= types

    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    mavutil.set_dialect("ardupilotmega")
    log = mavutil.mavlink_connection(str(tmp_path / "loop.tlog"))
    logged = set()
    while (msg := log.recv_match()) is not None:
        logged.add(msg.get_type())
    log.close()
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "SET_ATTITUDE_TARGET", "COMMAND_ACK"} <= logged
