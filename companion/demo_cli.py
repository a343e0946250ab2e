"""`companion demo`: its arguments, the flight it picks for a link, and the command (issue 13).

Split from companion/cli.py (the other commands) to keep both focused; the flight itself is
companion/demo.py.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from companion.cli import EXIT_STATUS_HELP, flight_exit_code
from companion.config import Config, ConfigError, load_config, replace_section
from companion.config_files import resolve_config
from companion.flight_table import print_flight as _print_flight

RADIO_FLIGHT_CONFIG = "mock_case2_radio"  # demo --link without --config: Case 2 for a radio link
SIK_FLIGHT_CONFIG = "mock_case2_sik"  # ... through a narrow (SiK-class) radio: slower, smoother
# demo --target-message auto: below this capacity (a SiK radio: 5760 B/s) the target reports
# in 40 B LOCAL_POSITION_NED, not 105 B FOLLOW_TARGET (at 20 Hz: 800 instead of 2100 B/s)
NARROW_LINK_BYTES_S = 20000


def add_demo(sub: Any) -> None:
    p = sub.add_parser(
        "demo", help="fly the built-in mock PX4 and its target end to end (Case 2)",
        description="Start sitl-mock with its moving target on free loopback ports and fly it with "
        "exactly the code of `companion run` (configs/mock_case2.toml), land, summarise.",
        epilog=EXIT_STATUS_HELP,
    )
    p.add_argument("--duration", type=float, default=20.0, help="seconds of tracking (default 20)")
    p.add_argument("--speed", type=float, default=1.0, help="mock speed factor (default 1)")
    p.add_argument("--seed", type=int, default=1, help="seed of the mock's disturbance")
    p.add_argument("--log", type=Path, default=Path("flights"), help="log directory")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--config", type=Path, default=None,
                   help="companion config (default configs/mock_case2.toml; with --link: "
                        "configs/mock_case2_radio.toml, the predictor on the TIMESYNC clock and "
                        "a downlink plan within the radio's capacity; through a SiK-class "
                        "radio configs/mock_case2_sik.toml)")
    p.add_argument("--transport", choices=("udp", "serial", "tcp"), default="udp",
                   help="the mock's onboard link: udp (as PX4 SITL, default), serial (a "
                        "pseudo-terminal pair, as a TELEM2 cable) or tcp")
    p.add_argument("--mock-config", type=Path, default=None, metavar="FILE|NAME",
                   help="the mock's vehicle (sitl-mock --config; default configs/mock.toml); "
                        "configs/mock_px4sih.toml answers like PX4 SIH (fly it with "
                        "--config configs/px4_sitl.toml)")
    p.add_argument("--target-message", choices=("auto", "follow_target", "local_position_ned"),
                   default="auto",
                   help="how the mock reports its target: FOLLOW_TARGET (105 B) or the target "
                        "system's LOCAL_POSITION_NED (40 B); auto (default): LOCAL_POSITION_NED "
                        f"through a --link narrower than {NARROW_LINK_BYTES_S} B/s, else "
                        "FOLLOW_TARGET")
    p.add_argument("--link", metavar="NAME", default=None,
                   help="fly through `companion link-emulator` with this profile "
                        "(configs/links/NAME.toml: wifi, sik57600, sik57600_lossy, lte, delay100)")
    p.add_argument("--virtual", action="store_true",
                   help="with --link: mock, radio and companion in one process on a virtual "
                        "clock (companion/sim/linked.py): the same bytes and code, no sockets, "
                        "reproducible from --seed and faster than real time (--speed and "
                        "--transport do not apply)")


def _link_capacity_from(profile: Any, cfg: Config, target_bytes_s: float) -> Config:
    """The radio's capacity for the downlink plan ([link] capacity_bytes_s) when the config
    gives none and the flight config asks for a plan (a [link] max_share below 1): the demo
    flies through that radio, so the plan must fit it (issue 13 item 4), with the mock's target
    reports (``target_bytes_s``) on the same link unless the config declares its own."""
    cap = profile.link.capacity_bytes_s
    if cfg.link.capacity_bytes_s > 0 or not cap > 0 or cfg.link.max_share >= 1.0:
        return cfg
    other = cfg.link.other_downlink_bytes_s or float(target_bytes_s)
    return replace_section(cfg, "link", capacity_bytes_s=float(cap), other_downlink_bytes_s=other)


def demo_flight_for_link(link: str | None, cfg: Config | None,
                         target_message: str) -> tuple[Config | None, str]:
    """(flight config, target message) of ``companion demo [--link NAME]`` (issue 13).

    Through a link without ``--config``: configs/mock_case2_radio.toml (the predictor on the
    TIMESYNC clock, a downlink plan within the radio's capacity, taken from the profile), or
    through one narrower than ``NARROW_LINK_BYTES_S`` (a SiK radio) configs/mock_case2_sik.toml;
    ``auto`` target reports: LOCAL_POSITION_NED (40 B) on a link narrower than
    ``NARROW_LINK_BYTES_S``, else FOLLOW_TARGET (105 B).  A bad profile: ConfigError, one line.
    """
    from companion.demo import TARGET_FRAME_B, TARGET_RATE_HZ

    if link is None:
        return cfg, ("follow_target" if target_message == "auto" else target_message)
    from companion.linkemu.profile import load_profile

    profile = load_profile(link)
    config_name, auto_message = flight_choice_for_capacity(profile.link.capacity_bytes_s)
    if cfg is None:
        cfg = load_config(resolve_config(config_name))
    if target_message == "auto":
        target_message = auto_message
    return _link_capacity_from(profile, cfg, TARGET_FRAME_B[target_message] * TARGET_RATE_HZ), \
        target_message


def link_flight_choice(link: str) -> tuple[str, str]:
    """(shipped flight config, target message) ``companion demo --link NAME`` picks without
    ``--config`` / with ``--target-message auto``: the SiK config and 40 B LOCAL_POSITION_NED
    reports through a link narrower than ``NARROW_LINK_BYTES_S``, else the radio config and
    FOLLOW_TARGET."""
    from companion.linkemu.profile import load_profile

    return flight_choice_for_capacity(load_profile(link).link.capacity_bytes_s)


def flight_choice_for_capacity(capacity_bytes_s: float) -> tuple[str, str]:
    """link_flight_choice for a profile already read: its capacity decides (0 = unlimited)."""
    narrow = 0 < capacity_bytes_s < NARROW_LINK_BYTES_S
    return ((SIK_FLIGHT_CONFIG, "local_position_ned") if narrow
            else (RADIO_FLIGHT_CONFIG, "follow_target"))


def cmd_demo(args: argparse.Namespace) -> int:
    from companion.app import RunError
    from companion.demo import print_link_budget, run_demo

    if not args.duration > 0:
        raise ConfigError(f"--duration must be > 0, got {args.duration}")
    cfg = load_config(args.config) if args.config is not None else None
    if args.mock_config is not None:  # a bad mock config: one line here, not a mock that won't start
        from sitl_mock.config import load_config as load_mock_config

        args.mock_config = resolve_config(args.mock_config).resolve()  # a path or shipped name
        load_mock_config(args.mock_config)  # its ConfigError is a ValueError: rc 2, one line
    if args.virtual and args.link is None:
        raise ConfigError("--virtual flies through an emulated radio: give it --link NAME")
    cfg, args.target_message = demo_flight_for_link(args.link, cfg, args.target_message)
    try:
        if args.virtual:
            from companion.sim.linked import fly_linked

            stem = "demo-virtual-" + time.strftime("%Y%m%d-%H%M%S", time.gmtime())
            summary, ok = fly_linked(args.link, cfg=cfg, duration_s=args.duration,
                                     seed=args.seed, log_dir=args.log, stem=stem,
                                     mock_config=args.mock_config,
                                     target_message=args.target_message)
        else:
            summary, ok = run_demo(args.duration, args.speed, args.log, not args.quiet,
                                   args.seed, cfg=cfg, mock_config=args.mock_config,
                                   link=args.link, target_message=args.target_message,
                                   transport=args.transport)
    except RunError as exc:
        print(f"companion demo: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(summary))
    else:
        source = cfg.source if cfg is not None else "mock_case2"
        _print_flight(summary, f"companion demo: mock PX4, Case 2 ({source})")
        print_link_budget(summary)
        if summary.get("link_emulator"):
            from companion.linkemu.edge import format_report

            print(format_report(summary["link_emulator"]))
    return flight_exit_code(summary, ok)
