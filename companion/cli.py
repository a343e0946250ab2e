"""Command line: parse arguments, load the config, call the job, print. Nothing else lives here."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from companion import __version__
from companion.config import Config, ConfigError, load_config, replace_section
from companion.config_files import config_path
from companion.flight_table import print_flight as _print_flight
from companion.io.url import OPTION_HELP

DEFAULT_FLIGHT_CONFIG = config_path("mock_case2")  # shipped: found in a checkout or installed
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
# exit codes of run / demo: 0 flown as planned, 1 failed, 2 bad input; 130 (128 + SIGINT, as a
# shell reports Ctrl-C) interrupted by Ctrl-C / SIGTERM, landed or stopped before take-off
EXIT_INTERRUPTED = 130
EXIT_STATUS_HELP = ("exit status: 0 flown as planned (tracked, landed, disarmed); 1 failed (no "
                    "autopilot, no target: not armed, failsafe, never tracked); 2 bad input; 130 "
                    "interrupted by Ctrl-C / SIGTERM (it lands first)")


def flight_exit_code(summary: dict[str, Any], ok: bool) -> int:
    """0 when the flight was flown as planned, 130 when interrupted, else 1."""
    if ok:
        return 0
    return EXIT_INTERRUPTED if summary.get("interrupted") else 1


def _add_simulate(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="controller and plant in one process, in lockstep (the paper's Section V)",
        description="Run the controller against the simulated plant in one process. "
        "Reproduces the paper's Case 1 / Case 2 with configs/paper_case1.toml / paper_case2.toml.",
    )
    p.add_argument("--config", required=True, help="TOML config (e.g. configs/paper_case2.toml)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the config's)")
    p.add_argument("--transmit", choices=("event", "periodic"),
                   help="event-triggered (36) or periodic streaming (default: the config's)")
    p.add_argument("--periodic-hz", type=float, help="rate of --transmit periodic, Hz")
    p.add_argument("--thrust", choices=("hold", "continuous"),
                   help="hold thrust between transmissions, or apply it continuously (paper)")
    p.add_argument("--ref-rate", type=float, default=0.0,
                   help="reference delivered as position reports at this rate, Hz (0: continuous)")
    p.add_argument("--ref-noise", type=float, default=0.0, help="report noise std, m")
    p.add_argument("--ref-latency", type=float, default=0.0, help="report latency, s")
    p.add_argument("--ref-drop", type=float, default=0.0, help="probability a report is lost")
    p.add_argument("--ref-gap", type=float, nargs=2, metavar=("START", "DURATION"),
                   help="no reports from START for DURATION seconds (a dropout)")
    p.add_argument("--seed", type=int, default=0, help="seed of disturbance and report noise")
    p.add_argument("--out", type=Path, help="write the paper's figures (PNG) and CSV here")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _add_run(sub: Any) -> None:
    p = sub.add_parser(
        "run", help="fly a PX4 (or the mock) over MAVLink with the event-triggered controller",
        description="Connect to a PX4 autopilot, enter OFFBOARD, arm, take off, approach and "
        "track the target's reports, then AUTO.LAND and wait for the disarm.",
        epilog=EXIT_STATUS_HELP,
    )
    p.add_argument("--target", required=True, metavar="URL", help=OPTION_HELP["autopilot"])
    p.add_argument("--config", default=None,
                   help="TOML config file or shipped name (PX4 SITL: px4_sitl; a real vehicle: a "
                   "config with its `companion identify` profile); without it only the built-in "
                   "mock is flown (mock_case2; detected by its AUTOPILOT_VERSION)")
    p.add_argument("--reference", choices=("follow-target", "local-position", "builtin"),
                   default="follow-target",
                   help="target reports: FOLLOW_TARGET or LOCAL_POSITION_NED of flight.target_sysid, "
                   "or the paper's (40) computed on the autopilot clock")
    p.add_argument("--reference-link", metavar="URL", help=OPTION_HELP["reference"])
    p.add_argument("--duration", type=float, default=20.0,
                   help="seconds of tracking (autopilot time) before landing (default 20)")
    p.add_argument("--log", type=Path, default=Path("flights"), help="directory of the .tlog + .jsonl")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    _add_signing(p)


def _add_signing(p: Any) -> None:
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing: sign everything sent with this 32-byte key (raw, 64 "
                   "hex digits or a passphrase; refused if group/others may read the file)")
    p.add_argument("--require-signed-telemetry", action="store_true",
                   help="with --signing-key: ignore (and count) unsigned frames from the autopilot")


def _signing_args(args: argparse.Namespace) -> tuple[bytes | None, bool]:
    """(key, require) from --signing-key / --require-signed-telemetry; errors are one line."""
    from companion.io.signing_key import load_signing_key

    if args.require_signed_telemetry and not args.signing_key:
        raise ConfigError("--require-signed-telemetry needs --signing-key FILE")
    key = load_signing_key(args.signing_key) if args.signing_key else None
    return key, bool(args.require_signed_telemetry)


def _add_tradeoff(sub: Any) -> None:
    from companion.tradeoff import grid_help

    p = sub.add_parser(
        "tradeoff",
        help="sweep trigger parameters and report conditions: RMSE vs setpoints per second",
        description="Sweep trigger parameters (y, theta, keep-alive, thrust term), gains and\n"
        "reference conditions over seeds, in parallel (local processes or a Dask scheduler);\n"
        "print a table of the grid points, write CSV tables and the trade-off plot with\n"
        "periodic-streaming baselines.",
        epilog=grid_help(), formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", required=True)
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2",
                   help="a grid axis (repeatable); the keys are listed below")
    p.add_argument("--seeds", type=int, default=3, help="runs per grid point (default 3)")
    p.add_argument("--ref-rate", type=float, default=20.0, help="report rate, Hz (0: ideal)")
    p.add_argument("--ref-noise", type=float, default=0.005, help="report noise std, m")
    p.add_argument("--workers", type=int, help="local processes (default: one per core)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="submit to this Dask scheduler instead (e.g. tcp://127.0.0.1:8786)")
    p.add_argument("--dask-timeout", type=float, default=10.0, metavar="S",
                   help="seconds to wait for the Dask scheduler (default 10)")
    p.add_argument("--out", type=Path, default=Path("out/tradeoff"),
                   help="folder for the CSV tables and tradeoff.png (default out/tradeoff)")
    p.add_argument("--json", action="store_true", help="print the aggregated points as JSON")


def cmd_tradeoff(args: argparse.Namespace) -> int:
    from companion import tradeoff as to

    load_config(args.config)  # a bad config is refused before any worker starts
    if args.seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {args.seeds}")
    grid = to.parse_grid(args.grid) if args.grid else dict(to.DEFAULT_GRID)
    specs = to.build_specs(args.config, grid, args.seeds, args.ref_rate, args.ref_noise)
    to.check_specs(specs)  # a grid value the config refuses is refused before any worker starts
    try:
        if args.dask is not None:
            if not args.dask_timeout > 0:
                raise ConfigError(f"--dask-timeout must be > 0, got {args.dask_timeout}")
            rows = to.sweep_dask(specs, args.dask, timeout_s=args.dask_timeout)
        else:
            rows = to.sweep(specs, workers=args.workers)
    except to.SweepError as exc:
        print(f"companion tradeoff: error: {exc}", file=sys.stderr)
        return 1
    points = to.aggregate(rows)
    cfg = load_config(args.config)
    paper = {"y": f"{cfg.trigger.y:g}"} if "y" in grid else {}
    title = (f"{Path(args.config).name}: reports {args.ref_rate:g} Hz, noise "
             f"{args.ref_noise * 1000:g} mm, {args.seeds} seeds")
    files = to.write_outputs(rows, points, args.out, paper, title)
    if args.json:
        print(json.dumps({"points": to.json_safe(points), "files": [str(f) for f in files]},
                         allow_nan=False))
    else:
        print(title)
        print(to.format_table(points))
        print("lost: runs that lost the target (" + to.LOST_RULE + "), left out of the means")
        for f in files:
            print(f"wrote {f}")
    return 0


def _add_identify(sub: Any) -> None:
    from companion.identify.command import add_identify_parser

    add_identify_parser(sub)


def build_parser() -> argparse.ArgumentParser:
    from companion.demo_cli import add_demo

    ap = argparse.ArgumentParser(
        prog="companion",
        description="Event-triggered, observer-based fuzzy tracking control over MAVLink "
        "(Kong, Liu, Zhao, Lam).",
    )
    ap.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    ap.add_argument("--log-level", type=str.upper, choices=LOG_LEVELS, default="WARNING",
                    help="level of the companion's python loggers on stderr (default WARNING)")
    sub = ap.add_subparsers(dest="command", required=True)
    _add_simulate(sub)
    _add_run(sub)
    add_demo(sub)
    from companion.flightlog.linkbudget_cli import add_linkbudget_parser
    from companion.flightlog.replay import add_replay_parser

    add_linkbudget_parser(sub)
    add_replay_parser(sub)
    from companion.linkemu.command import add_link_emulator_parser

    add_link_emulator_parser(sub)
    _add_tradeoff(sub)
    _add_identify(sub)
    return ap


def _apply_overrides(cfg: Config, args: argparse.Namespace) -> Config:
    changes: dict[str, Any] = {}
    if args.transmit:
        changes["transmit"] = args.transmit
    if args.periodic_hz is not None:
        if not args.periodic_hz > 0:
            raise ConfigError(f"--periodic-hz must be > 0, got {args.periodic_hz}")
        changes["periodic_hz"] = float(args.periodic_hz)
    if args.thrust:
        changes["thrust"] = args.thrust
    return replace_section(cfg, "trigger", **changes) if changes else cfg


def _print_summary(summary: dict[str, Any], cfg: Config) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"companion simulate: {cfg.source}")
    table.add_column("figure")
    table.add_column("value", justify="right")
    for key, value in summary.items():
        if isinstance(value, float):
            value = f"{value:.6g}"
        elif isinstance(value, dict):
            value = ", ".join(
                f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in value.items()
            )
        table.add_row(key, str(value))
    Console().print(table)


def cmd_simulate(args: argparse.Namespace) -> int:
    from companion.sim.metrics import summarize
    from companion.sim.reference import ReportSettings
    from companion.sim.runner import run

    cfg = _apply_overrides(load_config(args.config), args)
    reports = ReportSettings(args.ref_rate, args.ref_noise, args.ref_latency, args.ref_drop,
                             tuple(args.ref_gap) if args.ref_gap else None)
    duration = cfg.simulation.duration_s if args.duration is None else args.duration
    if not duration > 0:
        raise ConfigError(f"--duration must be > 0, got {duration}")

    if sys.stderr.isatty() and not args.json:
        from rich.progress import Progress

        with Progress(transient=True) as bar:
            task = bar.add_task("simulating", total=duration)
            res = run(cfg, reports, args.seed, duration, progress=lambda t: bar.update(task, completed=t))
    else:
        res = run(cfg, reports, args.seed, duration)
    summary = summarize(res, cfg.simulation.settle_s)
    summary["config"] = cfg.source
    summary["seed"] = args.seed
    summary["transmit"] = cfg.trigger.transmit
    summary["thrust"] = cfg.trigger.thrust
    if args.out:
        from companion.sim.output import write_outputs

        label = Path(cfg.source).stem
        summary["files"] = [str(p) for p in write_outputs(res, args.out, label)]
    if args.json:
        print(json.dumps(summary))
    else:
        _print_summary(summary, cfg)
    return 1 if res.diverged else 0


def cmd_run(args: argparse.Namespace) -> int:
    from companion.app import RunError, RunRequest, run_flight
    from companion.flight import FlightOptions

    cfg = load_config(args.config if args.config is not None else DEFAULT_FLIGHT_CONFIG)
    key, require = _signing_args(args)
    req = RunRequest(args.target, cfg, FlightOptions(reference=args.reference,
                     duration_s=args.duration, settle_s=cfg.simulation.settle_s,
                     mock_only=args.config is None),
                     args.log, reference_url=args.reference_link, verbose=not args.quiet,
                     signing_key=key, require_signed_telemetry=require)
    try:
        summary, ok = run_flight(req)
    except RunError as exc:
        print(f"companion run: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(summary))
    else:
        _print_flight(summary, f"companion run: {cfg.source}")
    return flight_exit_code(summary, ok)


def _cmd_demo(args: argparse.Namespace) -> int:
    from companion.demo_cli import cmd_demo

    return cmd_demo(args)


def _cmd_identify(args: argparse.Namespace) -> int:
    from companion.identify.command import cmd_identify

    return cmd_identify(args)


class _StderrHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """Writes to whatever ``sys.stderr`` is when a record comes (tests swap it)."""

    @property  # type: ignore[override]
    def stream(self) -> Any:
        return sys.stderr

    @stream.setter
    def stream(self, _value: Any) -> None:
        pass


def _configure_logging(level: str) -> None:
    """Our loggers (``companion.*``) at ``level`` on stderr, one line per record."""
    logger = logging.getLogger("companion")
    logger.setLevel(level)
    if not any(isinstance(h, _StderrHandler) for h in logger.handlers):  # main() may run again
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("companion %(levelname)s %(name)s: %(message)s"))
        logger.addHandler(handler)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _configure_logging(args.log_level)
    from companion.flightlog.linkbudget_cli import cmd_linkbudget
    from companion.flightlog.replay import cmd_replay
    from companion.linkemu.command import cmd_link_emulator

    handlers = {"simulate": cmd_simulate, "run": cmd_run, "demo": _cmd_demo,
                "link-budget": cmd_linkbudget, "replay": cmd_replay, "tradeoff": cmd_tradeoff,
                "identify": _cmd_identify, "link-emulator": cmd_link_emulator}
    try:
        return handlers[args.command](args)
    except (ConfigError, ValueError) as exc:
        print(f"companion {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"companion {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
