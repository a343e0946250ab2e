"""Well-framed messages with random payloads (right CRC, any field values) never break a handler.

The codec drops frames with a bad CRC, so random bytes mostly exercise the codec; this builds
*valid* frames of every message the mock handles, with random field bytes (NaN, inf, huge ints,
random targets), and checks no handler raises (the autopilot would count and log it).
"""

from __future__ import annotations

import re

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Autopilot
from sitl_mock.codec import _crc_x25

from .helpers import quiet_config

HANDLED = [mavlink.MAVLink_command_long_message, mavlink.MAVLink_command_int_message,
           mavlink.MAVLink_set_attitude_target_message,
           mavlink.MAVLink_set_position_target_local_ned_message, mavlink.MAVLink_set_mode_message,
           mavlink.MAVLink_ping_message, mavlink.MAVLink_timesync_message,
           mavlink.MAVLink_param_request_list_message, mavlink.MAVLink_param_request_read_message,
           mavlink.MAVLink_param_set_message, mavlink.MAVLink_heartbeat_message]


def frame(cls: type, payload: bytes, seq: int) -> bytes:
    header = bytes([0xFD, len(payload), 0, 0, seq & 0xFF, 255, 190]) + cls.id.to_bytes(3, "little")
    crc = _crc_x25(header[1:] + payload + bytes([cls.crc_extra]))
    return header + payload + crc.to_bytes(2, "little")


def test_random_payloads_of_handled_messages_never_raise() -> None:
    rng = np.random.default_rng(7)
    ap = Autopilot(quiet_config())
    acks = 0
    for i in range(3000):
        cls = HANDLED[i % len(HANDLED)]
        payload = bytearray(rng.bytes(cls.unpacker.size))
        if rng.random() < 0.5:  # address half of them to us, so the handlers really run
            payload = _address_to_mock(cls, payload)
        ap.receive(0, frame(cls, bytes(payload), i))
        if i % 50 == 0:
            ap.advance(ap.t_s + 0.02)
            out = ap.data_to_send()
            acks += sum(1 for _, b in out if b[7] == mavlink.MAVLINK_MSG_ID_COMMAND_ACK)
    errors = [e for e in ap.events if "error handling" in e]
    assert errors == []
    assert ap.counters()["ok"] == 3000
    assert acks > 100  # the command handlers did run


def _address_to_mock(cls: type, payload: bytearray) -> bytearray:
    """Set target_system = 1 and target_component = 1 where the message has them."""
    msg_fields = cls.ordered_fieldnames
    offset = 0
    fmt = cls.unpacker.format.lstrip("<")
    sizes = {"d": 8, "q": 8, "Q": 8, "f": 4, "i": 4, "I": 4, "h": 2, "H": 2, "b": 1, "B": 1,
             "c": 1, "s": 1}
    for name, (count, code) in zip(msg_fields, re.findall(r"(\d*)([a-zA-Z])", fmt)):
        n = int(count) if count else 1
        if name in ("target_system", "target_component") and code in "Bb":
            payload[offset] = 1
        offset += n * sizes[code]
    return payload
