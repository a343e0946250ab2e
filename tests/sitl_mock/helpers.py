"""A scripted MAVLink client for driving the sans-I/O autopilot in unit tests (no sockets)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import ONBOARD, Autopilot
from sitl_mock.codec import Decoder, Encoder
from sitl_mock.config import MockConfig, default_config

NAN = math.nan


def quiet_config(**plant: Any) -> MockConfig:
    """Defaults, disturbance off unless asked (deterministic numbers for flight tests)."""
    cfg = default_config()
    return dataclasses.replace(cfg, plant=dataclasses.replace(
        cfg.plant, **({"disturbance": False} | plant)))


class Client:
    """Talks to an Autopilot over one link as system 255/190; collects what it answers."""

    def __init__(self, ap: Autopilot, link: int = ONBOARD) -> None:
        self.ap = ap
        self.link = link
        self.enc = Encoder(255, 190)
        self.dec = Decoder()
        self.inbox: list[Any] = []

    def send(self, msg: Any) -> list[Any]:
        """Send ``msg``; return the messages the autopilot queued for this link in response."""
        self.poll()
        self.ap.receive(self.link, self.enc.encode(msg))
        return self.poll()

    def poll(self) -> list[Any]:
        new = []
        for link, data in self.ap.data_to_send():
            if link == self.link:
                new.extend(self.dec.decode_datagram(data))
        self.inbox.extend(new)
        return new

    def command(self, command: int, *params: float, target: int = 1) -> list[Any]:
        p = list(params) + [NAN] * (7 - len(params))
        return self.send(mavlink.MAVLink_command_long_message(target, 1, command, 0, *p))

    def ack(self, command: int, *params: float) -> int:
        acks = [m for m in self.command(command, *params) if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, acks
        assert acks[0].command == command
        return int(acks[0].result)

    def rates(self, thrust: float, p: float = 0.0, q: float = 0.0, r: float = 0.0,
              mask: int = 128) -> None:
        self.send(mavlink.MAVLink_set_attitude_target_message(
            0, 1, 1, mask, [1.0, 0.0, 0.0, 0.0], p, q, r, thrust))

    def position(self, x: float, y: float, z: float, yaw: float = 0.0) -> None:
        self.send(mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1101_1111_1000, x, y, z, 0, 0, 0, 0,
            0, 0, yaw, 0))

    def run(self, seconds: float, thrust: float | None = None, step_s: float = 0.05) -> None:
        """Advance simulated time; with ``thrust``, keep a body-rate setpoint stream alive."""
        end = self.ap.t_s + seconds
        while self.ap.t_s < end - 1e-9:
            if thrust is not None:
                self.rates(thrust)
            self.ap.advance(min(end, self.ap.t_s + step_s))
            self.poll()
            del self.inbox[:-5000]

    def last(self, kind: str) -> Any:
        for m in reversed(self.inbox):
            if m.get_type() == kind:
                return m
        raise AssertionError(f"no {kind} received")
