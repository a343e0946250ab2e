"""``companion identify``: its arguments and what it does with them (called by companion/cli.py).

    companion identify --target URL [--config BASE] [--out PROFILE.toml] [--json]
    companion identify FLIGHT.tlog [--config BASE] [--out PROFILE.toml] [--json]

The first flies the identification flight (companion/identify/mission.py) and fits its tlog;
the second fits a recorded flight.  Exit 0 when the rate delay and lag, the hover thrust and
the thrust scale were all identified (and the flight, if flown, landed), 1 otherwise (what is
missing is said), 2 on a usage error.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

from companion.config import Config, load_config
from companion.config_files import config_path
from companion.io.url import OPTION_HELP

DEFAULT_BASE = config_path("identify_base")  # shipped: found in a checkout or installed


def add_identify_parser(sub: Any) -> None:
    p = sub.add_parser(
        "identify", help="learn the vehicle from a flight: rate delay and lag, hover thrust",
        description="Fly a short identification flight (take-off, hover, small doublets on each "
        "body rate and on thrust, land) with --target, or take a recorded FLIGHT (.tlog), and fit "
        "per body axis the pure delay and first-order lag of the measured body rate behind the "
        "commanded one, the hover thrust and the thrust-to-acceleration scale.",
    )
    p.add_argument("flight", nargs="?", metavar="FLIGHT",
                   help="a recorded .tlog (or a directory: its newest) to fit instead of flying")
    p.add_argument("--target", metavar="URL", help="fly the identification on this "
                   + OPTION_HELP["autopilot"])
    p.add_argument("--config", help="base config: the nominal mass the thrust scale is for, the "
                   "limits and the take-off altitude (and with --hover paper the controller) "
                   "(default with --target: configs/identify_base.toml; with FLIGHT: the flight's "
                   "own config from its .jsonl sidecar, if any)")
    p.add_argument("--out", type=Path, help="write the vehicle profile (TOML) here")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    p.add_argument("--log", type=Path, default=Path("flights"),
                   help="directory of the identification flight's .tlog + .jsonl")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--rate-amplitude", type=float, default=0.5,
                   help="roll and pitch rate doublet amplitude, rad/s (default 0.5; yaw: 1.6 x)")
    p.add_argument("--thrust-fraction", type=float, default=0.2,
                   help="thrust doublet amplitude as a fraction of m_o g (default 0.2)")
    p.add_argument("--repeats", type=int, default=2, help="times the sequence is flown (default 2)")
    p.add_argument("--hover", choices=("cascade", "paper"), default="cascade",
                   help="who holds the hover between excitations: a slow cascade with margin for "
                   "an unknown delay (default) or the paper's controller of --config")


def _base_config(args: argparse.Namespace) -> tuple[Config | None, str | None]:
    if args.config:
        return load_config(args.config), args.config
    if args.target:
        return load_config(DEFAULT_BASE), "identify_base (shipped)"
    from companion.flight import load_recorded_flight
    from companion.flightlog.sidecar import sidecar_path_for
    from companion.flightlog.tlog import resolve_tlog

    side = sidecar_path_for(resolve_tlog(args.flight))
    if side is None:
        return None, None
    try:
        cfg, _, _, _ = load_recorded_flight(side)
    except (ValueError, KeyError, TypeError):
        return None, None
    return cfg, f"{cfg.source} (from {side.name})"


def cmd_identify(args: argparse.Namespace) -> int:
    from companion.app import RunError
    from companion.identify.analyze import AnalysisOptions, analyze
    from companion.identify.fit import IdentificationError
    from companion.identify.flightdata import read_flight
    from companion.identify.profile import missing, profile_text, write_profile

    if (args.flight is None) == (args.target is None):
        raise ValueError("give either FLIGHT (a recorded .tlog) or --target URL, not both")
    cfg, base = _base_config(args)
    out: dict[str, Any] = {}
    ok_flight = True
    if args.target:
        from companion.identify.hover import HoverGains
        from companion.identify.mission import ExcitationPlan
        from companion.identify.runner import fly_identification

        assert cfg is not None
        plan = ExcitationPlan(rate_amplitude_rad_s=args.rate_amplitude,
                              yaw_amplitude_rad_s=1.6 * args.rate_amplitude,
                              thrust_fraction=args.thrust_fraction, repeats=args.repeats)
        try:
            summary, ok_flight = fly_identification(
                args.target, cfg, plan, args.log, verbose=not args.quiet,
                hover=HoverGains() if args.hover == "cascade" else None)
        except RunError as exc:
            print(f"companion identify: error: {exc}", file=sys.stderr)
            return 1
        out["flight"] = summary
        flight = summary.get("tlog")
        if flight is None:
            print("companion identify: error: the flight wrote no tlog", file=sys.stderr)
            return 1
    else:
        flight = args.flight
    opt = AnalysisOptions(gravity_m_s2=cfg.vehicle.gravity_m_s2 if cfg else 9.81,
                          nominal_mass_kg=cfg.vehicle.nominal_mass_kg if cfg else 0.0)
    try:
        result = analyze(read_flight(flight), opt)
    except IdentificationError as exc:
        out["error"] = str(exc)
        _print(out, args.json)
        return 1
    out.update(result)
    out["base_config"] = base
    gaps = missing(result)
    if cfg is None and "thrust_scale_n" in gaps:
        result["errors"]["thrust_scale_n"] = ("no nominal mass: pass --config (the flight config "
                                              "the profile is for)")
    if args.out is not None:
        if gaps:
            out["profile"] = None
            out.setdefault("errors", {})["profile"] = f"not written: {', '.join(gaps)} missing"
        else:
            command = _command_line(args)
            write_profile(args.out, profile_text(result, command, str(flight), base,
                                                 args.out.name))
            out["profile"] = str(args.out)
    _print(out, args.json)
    return 0 if (ok_flight and not gaps) else 1


def _command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this identification (for the profile's header)."""
    parts = ["companion", "identify"]
    if args.flight is not None:
        parts.append(str(args.flight))
    else:
        parts += ["--target", args.target]
    if args.config:
        parts += ["--config", args.config]
    parts += ["--out", str(args.out)]
    if args.target:
        for flag, value, default in (("--rate-amplitude", args.rate_amplitude, 0.5),
                                     ("--thrust-fraction", args.thrust_fraction, 0.2),
                                     ("--repeats", args.repeats, 2)):
            if value != default:
                parts += [flag, f"{value:g}"]
        if args.hover != "cascade":
            parts += ["--hover", args.hover]
    return " ".join(shlex.quote(p) for p in parts)


def _print(out: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(out))
        return
    if "error" in out:
        print(f"companion identify: {out['error']}")
        return

    def ms(x: Any) -> str:
        return f"{x * 1e3:.1f} ms" if isinstance(x, float) else "-"

    print(f"identified from {out['source']}:")
    print(f"  rate_delay_s      {ms(out['rate_delay_s'])}   rate_tau_s {ms(out['rate_tau_s'])}")
    for name, a in out["axes"].items():
        print(f"    {name:<6} delay {ms(a['delay_s'])}, lag {ms(a['tau_s'])}, gain {a['gain']:.3f}, "
              f"R^2 {a['r2']:.4f}, NRMSE {a['nrmse']:.3f}, {a['n_samples']} samples")
    hv, sc = out.get("hover_thrust_norm"), out.get("thrust_scale_n")
    print(f"  hover_thrust_norm {hv:.4f}" if hv is not None else "  hover_thrust_norm -")
    print(f"  thrust_scale_n    {sc:.3f} N" if sc is not None else "  thrust_scale_n    -")
    for key, text in out.get("errors", {}).items():
        print(f"  {key}: {text}")
    if out.get("profile"):
        print(f"profile written: {out['profile']}")
