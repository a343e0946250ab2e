"""The link emulator's asyncio edge: the relay of companion/io/relay.py around a LinkChannel.

Addressing (as PX4 SITL and sitl-mock do it, the emulator standing in for each to the other)::

    companion  <->  [listen | emulator | autopilot_bind]  <->  autopilot (--autopilot)
    udp:HOST:14541   sends to --companion      binds where the autopilot sends (14540)

* Towards the autopilot the emulator takes the companion's place: it binds ``autopilot_bind``
  (default 127.0.0.1:14540, where PX4 SITL's onboard link and sitl-mock send from the start)
  and sends to ``autopilot`` (PX4 and the mock listen on 14580).
* Towards the companion it takes the autopilot's place: it binds ``listen`` and sends the
  autopilot's traffic to ``companion`` (default 127.0.0.1:14541, where ``companion run
  --target udp:127.0.0.1:14541`` listens) until the companion speaks, then to whoever last
  sent to ``listen`` (``companion run --target udpout:HOST:LISTEN`` works as well).

RADIO_STATUS, when the profile asks for it, is made by the companion's own radio: it goes to
the companion directly (no air time, no loss), encoded here (pymavlink's codec, no socket).
"""

from __future__ import annotations

import socket
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from companion.io.relay import Address, Relay, open_relay
from companion.linkemu.channel import DOWNLINK, LinkChannel, RadioStatus, seeded_rngs
from companion.linkemu.profile import LinkProfile

DEFAULT_AUTOPILOT_BIND: Address = ("127.0.0.1", 14540)
DEFAULT_COMPANION: Address = ("127.0.0.1", 14541)


class RadioChannel:
    """A :class:`LinkChannel` plus the RADIO_STATUS frames its profile injects (the channel
    protocol of companion/io/relay.py; side a = companion, side b = autopilot)."""

    def __init__(self, core: LinkChannel) -> None:
        self.core = core
        rs = core.profile.radio_status
        self._mav = mavlink.MAVLink(None, srcSystem=rs.sysid, srcComponent=rs.compid)
        self.radio_status_sent = 0

    def push(self, direction: int, data: bytes, t_s: float) -> None:
        self.core.push(direction, data, t_s)

    def pop_due(self, t_s: float) -> list[tuple[int, bytes]]:
        out = self.core.pop_due(t_s)
        for status in self.core.radio_status_due(t_s):
            out.append((DOWNLINK, self.encode(status)))
            self.radio_status_sent += 1
        return out

    def next_due_s(self) -> float | None:
        return self.core.next_due_s()

    def encode(self, s: RadioStatus) -> bytes:
        msg = mavlink.MAVLink_radio_status_message(s.rssi, s.remrssi, s.txbuf_free_pct, s.noise,
                                                   s.remnoise, s.rxerrors, s.fixed)
        data = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256  # pack() leaves seq alone; send() would not
        return data


async def open_emulator(profile: LinkProfile, seed: int, autopilot: Address, *,
                        listen: Address = ("127.0.0.1", 0),
                        autopilot_bind: Address = DEFAULT_AUTOPILOT_BIND,
                        companion: Address | None = DEFAULT_COMPANION) -> Relay:
    """Bind both sides and start emulating; the relay's ``channel`` is a :class:`RadioChannel`.

    ``companion`` None: the companion side learns its peer from the first datagram only."""
    if listen[0] != autopilot_bind[0]:
        raise ValueError("--listen and --autopilot-bind must be on the same address")
    autopilot = _resolve(autopilot)  # once: a name would be looked up on every datagram
    companion = _resolve(companion) if companion is not None else None
    channel = RadioChannel(LinkChannel(profile, seeded_rngs(seed)))
    return await open_relay(channel, companion, autopilot, learn=(True, False),
                            bind=listen[0], a_port=listen[1], b_port=autopilot_bind[1])


def _resolve(addr: Address) -> Address:
    try:
        return socket.gethostbyname(addr[0]), addr[1]
    except OSError:
        raise ValueError(f"cannot resolve host {addr[0]!r}") from None


def emulator_report(relay: Relay, profile: LinkProfile, seed: int,
                    duration_s: float) -> dict[str, Any]:
    """What the emulator carried, queued and dropped, per direction (JSON-ready)."""
    rep = channel_report(relay.channel, profile, seed, duration_s)
    rep["no_peer"] = relay.no_peer
    rep["send_errors"] = relay.send_errors
    return rep


def channel_report(channel: RadioChannel, profile: LinkProfile, seed: int,
                   duration_s: float) -> dict[str, Any]:
    """:func:`emulator_report` of the channel alone (also companion/sim/linked.py's)."""
    rep: dict[str, Any] = {"profile": profile.name, "source": profile.source, "seed": seed,
                           "duration_s": round(duration_s, 3),
                           "capacity_bytes_s": profile.link.capacity_bytes_s,
                           "duplex": profile.link.duplex, "air": profile.link.air}
    if channel.core.tdm_timing is not None:  # SiK's TDM: its round and where it started
        rep["tdm"] = {**channel.core.tdm_timing.as_dict(),
                      "phase_ms": round(1000.0 * (channel.core.tdm_phase_s or 0.0), 3)}
    rep.update(channel.core.report())
    for name in ("uplink", "downlink"):  # what was offered, per second of the emulator's run
        rep[name]["offered_bytes_s"] = (round(rep[name]["received_bytes"] / duration_s, 1)
                                        if duration_s > 0 else None)
    air = [rep["uplink"]["air_s"], rep["downlink"]["air_s"]]
    # the share of air time used: both directions of one channel (half), or the busier one
    rep["air_share"] = (round((sum(air) if profile.link.duplex == "half" else max(air))
                              / duration_s, 4) if duration_s > 0 else None)
    rep["pending"] = channel.core.pending()
    rep["radio_status_sent"] = channel.radio_status_sent
    return rep


def format_report(rep: dict[str, Any]) -> str:
    """A few readable lines of :func:`emulator_report`."""
    lines = [f"link-emulator {rep['profile']} (seed {rep['seed']}, {rep['duration_s']:g} s, "
             f"{rep['duplex']} duplex, capacity {rep['capacity_bytes_s']:g} B/s)"]
    if "tdm" in rep:
        t = rep["tdm"]
        lines.append(f"  SiK TDM: windows of {t['window_ms']:g} ms, {t['silence_ms']:g} ms of "
                     f"silence, round {t['round_ms']:g} ms, {t['byte_us']:g} us per byte")
    for name in ("uplink", "downlink"):
        c = rep[name]
        drops = ", ".join(f"{k} {v}" for k, v in c["dropped"].items())
        delay = "-" if c["mean_delay_ms"] is None else f"{c['mean_delay_ms']:.1f}"
        lines.append(f"  {name:8s} carried {c['carried']}/{c['received']} datagrams "
                     f"({c['carried_bytes']} B), dropped {drops}; peak queue "
                     f"{c['peak_queue_bytes']} B, delay mean {delay} / max "
                     f"{c['max_delay_ms']:.1f} ms (sent late by the host: mean "
                     f"{c['mean_late_ms'] or 0.0:.1f} / max {c['max_late_ms']:.1f} ms)")
    share = "-" if rep.get("air_share") is None else f"{100.0 * rep['air_share']:.1f} %"
    lines.append(f"  air time used {share}; radio_status sent {rep['radio_status_sent']}, "
                 f"pending {rep['pending']}")
    return "\n".join(lines)
