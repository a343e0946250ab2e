"""What a SiK radio's TDM makes a flight's datagrams wait, next to the sik57600 profile's draw.

    python benchmarks/sik_tdm_wait.py [--seconds 60] [--seed 1] [--json]
                                      [--profiles sik57600,sik57600_tdm,sik57600_tdm33]

The sik57600 profile (configs/links/sik57600.toml) models the wait for air time as an
independent U(0, 80 ms) per datagram, delivered in order.  A SiK radio schedules its air by a
TDM round instead (ArduPilot/SiK, Firmware/radio/tdm.c); sik57600_tdm is the same radio with
that schedule (``[link] air = "tdm"``, companion/linkemu/tdm.py: 113.4 ms windows per radio,
a 235 ms round at AIR_SPEED 64, an idle radio yields its window), and sik57600_tdm33 the
same with SiK's MAX_WINDOW lowered to 33 ms (a 74 ms round).  One offered traffic goes
through ``companion.linkemu.channel.LinkChannel`` with each profile, exactly as ``companion
link-emulator`` carries it, and each datagram's delay is read off the deliveries (measured on
the emulator; the TDM schedule itself is a model of the firmware, not measured on a radio).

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
from companion.linkemu.tdm import TdmTiming  # noqa: E402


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
    ap.add_argument("--profiles", default="sik57600,sik57600_tdm,sik57600_tdm33")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    traffic = offered_traffic(args.seconds, np.random.default_rng(args.seed))
    names = [n for n in args.profiles.split(",") if n]
    rows = {}
    for name in names:
        d = profile_delays(traffic, name, args.seed)
        rows[name] = {"uplink": summary(d[UPLINK]), "downlink": summary(d[DOWNLINK])}
    offered = [sum(s for _, d, s in traffic if d == direction) / args.seconds
               for direction in (UPLINK, DOWNLINK)]
    timing = TdmTiming.from_air_rate(64).as_dict()
    result = {"seconds": args.seconds, "seed": args.seed,
              "offered_bytes_s": {"uplink": round(offered[0]), "downlink": round(offered[1])},
              "tdm_timing_air_speed_64": timing, "rows": rows}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"# SiK TDM (tdm.c, AIR_SPEED 64, no ECC): {timing['byte_us']} us per byte, "
          f"packet_latency {timing['packet_latency_ms']} ms, window {timing['window_ms']} ms per "
          f"radio, silence {timing['silence_ms']} ms, round {timing['round_ms']} ms")
    print(f"# offered {result['offered_bytes_s']['uplink']} B/s up, "
          f"{result['offered_bytes_s']['downlink']} B/s down, {args.seconds:g} s, seed {args.seed}; "
          f"delays through LinkChannel, offered -> delivered")
    print("| profile | direction | datagrams | p5 ms | median ms | p95 ms | max ms | std ms | "
          "lag-1 corr |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in names:
        for direction in ("uplink", "downlink"):
            s = rows[name][direction]
            print(f"| {name} | {direction} | {s['n']} | {s['p5_ms']} | {s['median_ms']} | "
                  f"{s['p95_ms']} | {s['max_ms']} | {s['std_ms']} | {s['lag1_corr']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
