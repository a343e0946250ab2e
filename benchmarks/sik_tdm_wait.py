"""What a SiK radio's TDM would make a flight's datagrams wait, next to the sik57600 profile.

    python benchmarks/sik_tdm_wait.py [--seconds 60] [--seed 1] [--profile sik57600] [--json]

The sik57600 profile (configs/links/sik57600.toml) models the wait for air time as an
independent U(0, 80 ms) per datagram, delivered in order.  A SiK radio schedules its air by a
TDM round instead (ArduPilot/SiK, Firmware/radio/tdm.c), and this script puts the two side by
side for one offered traffic:

* **profile (measured)**: the datagrams go through ``companion.linkemu.channel.LinkChannel``
  with the profile, exactly as ``companion link-emulator`` carries them; their delays are read
  off its deliveries.
* **TDM model (computed, not measured on a radio)**: the same datagrams through a model of
  tdm.c's schedule at AIR_SPEED 64 without ECC (its defaults): 9 ticks of 16 us per byte,
  packet_latency 13 x 9 + 13 ticks (2.08 ms), a transmit window of 3 x (packet_latency + 248 B)
  = 113.4 ms per side, a silence of 2 x packet_latency between windows (round 235 ms).  A
  radio sends in its own window, whole datagrams up to 248 B per air packet that fit what is
  left of the window, packet_latency of gap after each packet; with nothing to send it sends a
  zero-length packet and yields the rest of its window (``transmit_yield``), which the other
  radio may then use (``bonus_transmit``); a yield is never taken back.  Bytes reach and leave
  each radio over a 57 600 baud UART (5 760 B/s).  Not modelled: the statistics packet sent
  instead of a yield twice a second, frequency hopping, LBT, duty cycle, loss.

The offered traffic is a SiK demo flight's, by stream (``companion demo --link sik57600``
measured 650-760 B/s up, 2 100-2 130 B/s down): up, setpoints (51 B) at event instants about
12 per second and at least 10 ms apart, TIMESYNC (30 B) at 4 Hz, HEARTBEAT (21 B) at 1 Hz;
down, LOCAL_POSITION_NED (40 B) and ATTITUDE_QUATERNION (44 B) at 20 Hz, ATTITUDE_TARGET (48 B)
at 5 Hz, TIMESYNC (30 B) at 4 Hz, HEARTBEAT (21 B) and a 60 B status message at 1 Hz.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from companion.linkemu.channel import DOWNLINK, UPLINK, LinkChannel, seeded_rngs  # noqa: E402
from companion.linkemu.profile import load_profile  # noqa: E402

TICK_S = 16e-6  # tdm.c's timer2 tick
UART_B_S = 5760.0  # 57 600 baud 8N1, both radios' serial ports


class TdmTiming:
    """tdm_init()'s numbers for an air rate in kbit/s, without Golay ECC."""

    def __init__(self, air_rate_kbit_s: int = 64, max_packet: int = 252, trailer: int = 4) -> None:
        self.ticks_per_byte = (8 + 8_000_000 // (air_rate_kbit_s * 1000)) // 16 + 1
        self.packet_latency = (8 + 10 // 2) * self.ticks_per_byte + 13
        self.max_payload = max_packet - trailer
        self.trailer = trailer
        self.silence = 2 * self.packet_latency
        self.window = 3 * (self.packet_latency + self.max_payload * self.ticks_per_byte)

    def as_dict(self) -> dict[str, float]:
        ms = 1000.0 * TICK_S
        return {"byte_us": round(self.ticks_per_byte * TICK_S * 1e6, 1),
                "packet_latency_ms": round(self.packet_latency * ms, 2),
                "window_ms": round(self.window * ms, 1), "silence_ms": round(self.silence * ms, 2),
                "round_ms": round(2 * (self.window + self.silence) * ms, 1)}


def offered_traffic(seconds: float, rng: np.random.Generator) -> list[tuple[float, int, int]]:
    """(time s, direction, bytes) of one flight's datagrams, in time order (module docstring)."""
    out: list[tuple[float, int, int]] = []

    def stream(direction: int, period_s: float, size: int, phase_s: float) -> None:
        out.extend((phase_s + k * period_s, direction, size) for k in range(int(seconds / period_s)))

    stream(UPLINK, 1.0, 21, 0.3)
    stream(UPLINK, 0.25, 30, 0.1)
    t = 0.0
    while True:
        t += 0.01 + rng.exponential(1.0 / 12.0 - 0.01)
        if t >= seconds:
            break
        out.append((t, UPLINK, 51))
    for period_s, size, phase_s in ((0.05, 40, 0.0), (0.05, 44, 0.013), (0.2, 48, 0.07),
                                    (0.25, 30, 0.12), (1.0, 21, 0.5), (1.0, 60, 0.8)):
        stream(DOWNLINK, period_s, size, phase_s)
    out.sort()
    return out


def profile_delays(traffic: list[tuple[float, int, int]], profile_name: str,
                   seed: int) -> list[list[float]]:
    """Each carried datagram's offered -> delivered delay through LinkChannel, per direction."""
    channel = LinkChannel(load_profile(profile_name), seeded_rngs(seed))
    sent: dict[bytes, tuple[int, float]] = {}
    delays: list[list[float]] = [[], []]

    def collect(t_s: float) -> None:
        channel.radio_status_due(t_s)  # the status reports go to the host, not over the air
        for _direction, data in channel.pop_due(t_s):
            d, t0 = sent.pop(data[:4])
            delays[d].append(t_s - t0)

    for seq, (t_s, direction, size) in enumerate(traffic):
        while (nxt := channel.next_due_s()) is not None and nxt < t_s:
            collect(nxt)
        key = seq.to_bytes(4, "little")
        sent[key] = (direction, t_s)
        channel.push(direction, key + bytes(size - 4), t_s)
    while (nxt := channel.next_due_s()) is not None and channel.pending():
        collect(nxt)
    return delays


def tdm_delays(traffic: list[tuple[float, int, int]], timing: TdmTiming,
               phase_s: float) -> list[list[float]]:
    """Each datagram's delay through the TDM model (module docstring), per direction."""
    tpb, lat = timing.ticks_per_byte * TICK_S, timing.packet_latency * TICK_S
    window_s, silence_s = timing.window * TICK_S, timing.silence * TICK_S
    # per side: [time the datagram's last byte reached the radio, bytes, offered time]
    queues: list[list[tuple[float, int, float]]] = [[], []]
    uart_free = [0.0, 0.0]
    for t_s, direction, size in traffic:
        done = max(t_s, uart_free[direction]) + size / UART_B_S
        uart_free[direction] = done
        queues[direction].append((done, size, t_s))
    head = [0, 0]
    delays: list[list[float]] = [[], []]
    end_s = traffic[-1][0] + 1.0
    k, t = 0, 0.0
    while (w0 := phase_s + k * (window_s + silence_s)) < end_s:
        owner = k % 2  # windows alternate: uplink's radio, then the vehicle's
        w1 = w0 + window_s
        t = max(t, w0)
        sender, yielded = owner, False
        while True:
            room = int((w1 - t - lat) / tpb) - timing.trailer - 1  # max_xmit of tdm.c
            if room < 1:
                break
            q, i = queues[sender], head[sender]
            n, size = 0, 0
            while (i + n < len(q) and q[i + n][0] <= t
                   and size + q[i + n][1] <= min(room, timing.max_payload)):
                size += q[i + n][1]
                n += 1
            if n == 0:
                if sender == owner and not yielded:  # a zero-length packet: the window yielded
                    t += lat + timing.trailer * tpb
                    yielded, sender = True, 1 - owner
                    continue
                if sender != owner:  # the bonus holder has nothing either: it yields too
                    break
                t = min(q[i][0] if i < len(q) else end_s, w1)  # wait for a byte to arrive
                continue
            t_air_end = t + lat + (size + timing.trailer) * tpb
            out_free = t_air_end
            for j in range(n):  # the far radio writes them out over its UART, in order
                out_free += q[i + j][1] / UART_B_S
                delays[sender].append(out_free - q[i + j][2])
            head[sender] += n
            t = t_air_end + lat  # transmit_wait after a packet
        t = max(t, w1 + silence_s)
        k += 1
    return delays


def summary(delays_s: list[float]) -> dict[str, float | int]:
    x = 1000.0 * np.asarray(delays_s)
    return {"n": int(x.size), "p5_ms": round(float(np.percentile(x, 5)), 1),
            "median_ms": round(float(np.median(x)), 1),
            "p95_ms": round(float(np.percentile(x, 95)), 1), "max_ms": round(float(x.max()), 1),
            "std_ms": round(float(x.std()), 1),
            # how alike consecutive datagrams' waits are (0: independent draws)
            "lag1_corr": round(float(np.corrcoef(x[:-1], x[1:])[0, 1]), 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--profile", default="sik57600")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    traffic = offered_traffic(args.seconds, rng)
    timing = TdmTiming()
    round_s = 2 * (timing.window + timing.silence) * TICK_S
    rows = {"profile": profile_delays(traffic, args.profile, args.seed),
            "tdm_model": tdm_delays(traffic, timing, float(rng.uniform(0.0, round_s)))}
    offered = [sum(s for _, d, s in traffic if d == direction) / args.seconds
               for direction in (UPLINK, DOWNLINK)]
    result = {"profile": args.profile, "seconds": args.seconds, "seed": args.seed,
              "offered_bytes_s": {"uplink": round(offered[0]), "downlink": round(offered[1])},
              "tdm_timing": timing.as_dict(),
              "rows": {name: {"uplink": summary(d[UPLINK]), "downlink": summary(d[DOWNLINK])}
                       for name, d in rows.items()}}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    t = result["tdm_timing"]
    print(f"# SiK TDM (tdm.c, AIR_SPEED 64, no ECC): {t['byte_us']} us per byte, packet_latency "
          f"{t['packet_latency_ms']} ms, window {t['window_ms']} ms per side, silence "
          f"{t['silence_ms']} ms, round {t['round_ms']} ms")
    print(f"# offered {result['offered_bytes_s']['uplink']} B/s up, "
          f"{result['offered_bytes_s']['downlink']} B/s down, {args.seconds:g} s, seed {args.seed}")
    print("| model | direction | datagrams | p5 ms | median ms | p95 ms | max ms | std ms | "
          "lag-1 corr |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, label in (("profile", f"{args.profile} profile (LinkChannel, measured)"),
                        ("tdm_model", "TDM model after tdm.c (computed)")):
        for direction in ("uplink", "downlink"):
            s = result["rows"][name][direction]
            print(f"| {label} | {direction} | {s['n']} | {s['p5_ms']} | {s['median_ms']} | "
                  f"{s['p95_ms']} | {s['max_ms']} | {s['std_ms']} | {s['lag1_corr']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
