"""``sitl-mock`` / ``python -m sitl_mock``: a mock PX4 (and a moving target) on UDP (the onboard
link also on a serial port, a pseudo-terminal or TCP: ``--serial``, ``--tcp``).

Thin: parse the flags, load and adjust the configuration, run the asyncio server, print.  Exit
status 0 on a clean stop, 2 on a usage or start-up error (bad config, busy port), printed as a
single line.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import logging
import sys

from sitl_mock.config import ConfigError, MockConfig, default_config, load_config, with_instance
from sitl_mock.server import MockError, RunOptions, serve
from sitl_mock.signing import SigningKeyError, load_key


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    try:
        value = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad port in {text!r}") from None
    if not 0 < value <= 65535:
        raise argparse.ArgumentTypeError(f"bad port in {text!r}")
    return host, value


def _port(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"bad port {text!r}")
    return value


def _nonneg(text: str) -> float:
    value = float(text)
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def _version() -> str:
    """The version of the distribution the mock ships in (it imports nothing from companion)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("companion")
    except PackageNotFoundError:
        return "(not installed)"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="sitl-mock",
        description="Mock PX4 autopilot (system 1, MAVLink 2 over UDP) with a moving target.")
    ap.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    ap.add_argument("--config", help="TOML configuration (default: built-in = configs/mock.toml)")
    ap.add_argument("--instance", type=int, default=0,
                    help="PX4 SITL instance N: ports 14540+N, 14580+N, 18570+N")
    ap.add_argument("--bind", metavar="ADDRESS",
                    help="local address both links bind to (default 127.0.0.1: this machine "
                    "only; 0.0.0.0 answers every interface)")
    ap.add_argument("--onboard-port", type=_port, help="local port of the onboard link (14580)")
    ap.add_argument("--onboard-remote", type=_host_port,
                    help="HOST:PORT the onboard link sends to (127.0.0.1:14540)")
    ap.add_argument("--serial", metavar="DEVICE[:BAUD]|pty",
                    help="the onboard link on this serial port instead of UDP (BAUD default "
                         "921600); 'pty': a new pseudo-terminal pair, its path in the ready line "
                         "(onboard_serial), for companion run --target serial:///dev/pts/N:921600")
    ap.add_argument("--tcp", type=_port, metavar="PORT",
                    help="the onboard link served on this TCP port instead of UDP (0: a free "
                         "port, in the ready line as onboard_tcp), for --target tcp://HOST:PORT")
    ap.add_argument("--data-rate", type=_nonneg, metavar="B/S",
                    help="PX4's MAV_X_RATE of the onboard link: streams slowed together to fit "
                         "(0: no limit; PX4 on a serial radio: baud / 20, e.g. 2880 at 57600)")
    ap.add_argument("--gcs-port", type=_port, help="local port of the GCS link (18570)")
    ap.add_argument("--gcs-remote", type=_host_port,
                    help="HOST:PORT the GCS link sends to (127.0.0.1:14550)")
    ap.add_argument("--speed", type=float, default=1.0,
                    help="simulated seconds per real second (like PX4_SIM_SPEED_FACTOR)")
    ap.add_argument("--max-catch-up", type=float, default=0.02, metavar="S",
                    help="simulated seconds the clock may advance in one step after a host stall "
                    "(the simulation slows down instead); 0 = follow the wall clock exactly")
    ap.add_argument("--lockstep", action="store_true",
                    help="simulated time advances only when the onboard client sends "
                         "SYSTEM_TIME (time_boot_ms = advance to); deterministic")
    ap.add_argument("--target", action=argparse.BooleanOptionalAction, default=None,
                    help="send the moving target's reports (default: config)")
    ap.add_argument("--target-rate", type=_nonneg, metavar="HZ", help="target report rate")
    ap.add_argument("--target-noise", type=_nonneg, metavar="M",
                    help="std. dev. of the target position noise, m")
    ap.add_argument("--target-dropout", type=_nonneg, metavar="P",
                    help="probability a target report is dropped")
    ap.add_argument("--target-sysid", type=int, metavar="ID", help="target system id (2)")
    ap.add_argument("--target-message", choices=("follow_target", "local_position_ned"))
    ap.add_argument("--disturbance", action=argparse.BooleanOptionalAction, default=None,
                    help="disturbance (41) on/off (default: config)")
    ap.add_argument("--seed", type=int, help="seed of the plant's disturbance noise")
    ap.add_argument("--truth", metavar="FILE", help="write the ground truth (JSON Lines) here")
    ap.add_argument("--duration", type=_nonneg, default=0.0, metavar="S",
                    help="stop after S simulated seconds (0: run until Ctrl-C / SIGTERM)")
    ap.add_argument("--status-interval", type=_nonneg, default=10.0, metavar="S",
                    help="wall seconds between status lines on stderr (0: none)")
    ap.add_argument("--signing-key", metavar="FILE",
                    help="require MAVLink 2 signing with this 32-byte key (raw, 64 hex digits "
                         "or a passphrase; the file must not be readable by group/others); "
                         "everything the mock sends is signed")
    ap.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    return ap


def apply_flags(cfg: MockConfig, args: argparse.Namespace) -> MockConfig:
    """The configuration with the command-line overrides applied (validated again)."""
    if args.instance < 0:
        raise ConfigError("--instance must be >= 0")
    cfg = with_instance(cfg, args.instance)
    link = cfg.link
    if args.bind:
        link = dataclasses.replace(link, bind_address=args.bind)
    if args.onboard_port is not None:
        link = dataclasses.replace(link, onboard_local_port=args.onboard_port)
    if args.onboard_remote:
        link = dataclasses.replace(link, onboard_remote_address=args.onboard_remote[0],
                                   onboard_remote_port=args.onboard_remote[1])
    if args.data_rate is not None:
        link = dataclasses.replace(link, onboard_data_rate_bytes_s=args.data_rate)
    if args.gcs_port is not None:
        link = dataclasses.replace(link, gcs_local_port=args.gcs_port)
    if args.gcs_remote:
        link = dataclasses.replace(link, gcs_remote_address=args.gcs_remote[0],
                                   gcs_remote_port=args.gcs_remote[1])
    target = cfg.target
    changes = {
        "enabled": args.target, "rate_hz": args.target_rate, "noise_m": args.target_noise,
        "dropout_prob": args.target_dropout, "system_id": args.target_sysid,
        "message": args.target_message,
    }
    target = dataclasses.replace(target, **{k: v for k, v in changes.items() if v is not None})
    plant = cfg.plant
    if args.disturbance is not None:
        plant = dataclasses.replace(plant, disturbance=args.disturbance)
    if args.seed is not None:
        plant = dataclasses.replace(plant, seed=args.seed)
    try:
        return dataclasses.replace(cfg, link=link, target=target, plant=plant)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("<config>", "command line")) from None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(message)s")
    if not args.speed > 0.0:
        print("sitl-mock: error: --speed must be > 0", file=sys.stderr)
        return 2
    try:
        cfg = load_config(args.config) if args.config else default_config()
        cfg = apply_flags(cfg, args)
    except ConfigError as exc:
        print(f"sitl-mock: error: {exc}", file=sys.stderr)
        return 2
    key = None
    if args.signing_key:
        try:
            key = load_key(args.signing_key)
        except SigningKeyError as exc:
            print(f"sitl-mock: error: {exc}", file=sys.stderr)
            return 2
    if args.serial is not None and args.tcp is not None:
        print("sitl-mock: error: --serial and --tcp both carry the onboard link: give one",
              file=sys.stderr)
        return 2
    opts = RunOptions(speed=args.speed, duration_s=args.duration, truth_path=args.truth,
                      status_interval_s=args.status_interval, lockstep=args.lockstep,
                      signing_key=key, max_catch_up_s=args.max_catch_up,
                      serial=args.serial, tcp_port=args.tcp)
    try:
        counters = asyncio.run(serve(cfg, opts))
    except MockError as exc:
        print(f"sitl-mock: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"sitl-mock: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    print("sitl-mock counters " + json.dumps(counters), file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
