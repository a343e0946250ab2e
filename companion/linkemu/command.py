"""``companion link-emulator``: a radio link between the companion and any autopilot on loopback.

Prints ``link-emulator ready {json}`` (its ports) once both sockets are bound, runs until
SIGINT/SIGTERM (or ``--duration``), then prints what it carried, queued and dropped per
direction (``--json``: one JSON object).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
from typing import Any

from companion.config import ConfigError
from companion.io.relay import Address
from companion.linkemu.edge import (
    DEFAULT_AUTOPILOT_BIND,
    DEFAULT_COMPANION,
    emulator_report,
    format_report,
    open_emulator,
)
from companion.linkemu.profile import LinkProfile, load_profile, profile_names


def host_port(text: str) -> Address:
    """``HOST:PORT`` (or ``:PORT``, host 127.0.0.1) for argparse; a one-line error otherwise."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host or "127.0.0.1", int(port)


def add_link_emulator_parser(sub: Any) -> None:
    p = sub.add_parser(
        "link-emulator", help="emulate a radio link (SiK, WiFi, LTE ...) between the companion "
        "and an autopilot on loopback",
        description="Sit between the companion and an autopilot (sitl-mock, PX4 SITL) as each "
        "would see the other: capacity, half/full duplex, queues with tail drop, latency and "
        "jitter in order, random and burst loss, optional RADIO_STATUS; seeded. "
        "Profiles: configs/links/*.toml. With PX4 SITL or sitl-mock on their default ports: "
        "`companion link-emulator --profile sik57600 --autopilot 127.0.0.1:14580` and "
        "`companion run --target udp:127.0.0.1:14541`.")
    p.add_argument("--profile", required=True, metavar="NAME",
                   help=f"link profile: {', '.join(profile_names())} or a .toml file")
    p.add_argument("--autopilot", required=True, type=host_port, metavar="HOST:PORT",
                   help="where the autopilot listens (PX4 SITL / sitl-mock: 127.0.0.1:14580)")
    p.add_argument("--listen", type=host_port, default=("127.0.0.1", 0), metavar="HOST:PORT",
                   help="the emulator's port for the companion (default: a free one, printed)")
    p.add_argument("--companion", type=host_port, default=DEFAULT_COMPANION, metavar="HOST:PORT",
                   help="where the autopilot's traffic goes until the companion has spoken "
                   "(default 127.0.0.1:14541: companion run --target udp:127.0.0.1:14541)")
    p.add_argument("--autopilot-bind", type=host_port, default=DEFAULT_AUTOPILOT_BIND,
                   metavar="HOST:PORT", help="the emulator's port for the autopilot, where the "
                   "autopilot sends (default 127.0.0.1:14540, as PX4 SITL and sitl-mock do)")
    p.add_argument("--seed", type=int, default=0, help="seed of loss and jitter (default 0)")
    p.add_argument("--duration", type=float, default=0.0, help="seconds (0: until Ctrl-C)")
    p.add_argument("--json", action="store_true", help="print the counts as one JSON object")


async def serve(profile: LinkProfile, args: argparse.Namespace) -> dict[str, Any]:
    """Run the emulator until a signal or ``args.duration``; return its report."""
    loop = asyncio.get_running_loop()
    try:
        relay = await open_emulator(profile, args.seed, args.autopilot, listen=args.listen,
                                    autopilot_bind=args.autopilot_bind, companion=args.companion)
    except OSError as exc:
        raise ConfigError(f"cannot bind {args.listen[0]}:{args.listen[1]} / "
                          f"{args.autopilot_bind[0]}:{args.autopilot_bind[1]}: "
                          f"{exc.strerror or exc}") from None
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    ready = {"profile": profile.name, "listen": [args.listen[0], relay.a_port],
             "autopilot_bind": [args.autopilot_bind[0], relay.b_port],
             "autopilot": list(args.autopilot), "companion": list(args.companion)}
    print("link-emulator ready " + json.dumps(ready), flush=True)
    try:
        await asyncio.wait_for(stop.wait(), args.duration if args.duration > 0 else None)
    except TimeoutError:
        pass
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    relay.flush()  # what is due now still goes out; what is still queued is 'pending'
    rep = emulator_report(relay, profile, args.seed, relay.now_s())  # the channel's time base
    relay.close()
    return rep


def cmd_link_emulator(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    if args.duration < 0:
        raise ConfigError(f"--duration must be >= 0, got {args.duration}")
    rep = asyncio.run(serve(profile, args))
    if args.json:
        print(json.dumps(rep), flush=True)
    else:
        print(format_report(rep), flush=True)
    return 0

