"""``companion link-budget``: the tables and the command around companion/flightlog/linkbudget.py
(the computation stays there, so the JSON, the tables and the demo's summary share it)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from companion.flightlog.linkbudget import (
    DEFAULT_RADIOS_B_S,
    report,
)
from companion.flightlog.tlog import choose_tlog


def _fmt(v: Any, spec: str = ".4g") -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def print_report(rep: dict[str, Any], console: Any = None) -> None:
    """Print the report as rich tables (setpoints, baselines, radios, messages)."""
    from rich.console import Console
    from rich.table import Table

    con = console if console is not None else Console()
    sp, iv, rate = rep["setpoints"], rep["interval_s"], rep["setpoint_rate_hz"]
    t = Table(title=f"link budget: {rep.get('tlog', '')}", show_header=False)
    t.add_column("what")
    t.add_column("value", justify="right")
    t.add_row("flight duration", f"{rep['duration_s']:.2f} s")
    t.add_row("frames / bytes", f"{rep['frames']} / {rep['bytes']} B")
    for d in ("uplink", "downlink"):
        row = rep["by_direction"][d]
        t.add_row(f"{d} frames / bytes", f"{row['frames']} / {row['bytes']} B "
                  f"({_fmt(row['bytes_per_s'], '.1f')} B/s)")
    t.add_row("direction from", rep["direction_source"])
    t.add_row("time base", rep["time_base"] + (f" (x{rep['time_scale']:.3g} of the tlog clock)"
                                               if rep["time_base"] == "vehicle" else ""))
    t.add_row("setpoints (SET_ATTITUDE_TARGET)", f"{sp['count']} / {sp['bytes']} B"
              + (" (signed)" if sp["signed"] else ""))
    t.add_row("by cause", ", ".join(f"{k}={v}" for k, v in sp["by_cause"].items()) or "-")
    t.add_row("rate mean / peak in 1 s", f"{_fmt(rate['mean'])} Hz / {_fmt(rate['peak_1s'])} Hz")
    t.add_row("interval min / median / p95 / max",
              " / ".join(_fmt(iv[k], ".4f") for k in ("min", "median", "p95", "max")) + " s")
    if rep["defects"]["count"]:
        t.add_row("[red]defects[/red]", f"{rep['defects']['count']} runs, "
                  f"{rep['defects']['bad_bytes']} bytes skipped "
                  f"({rep['defects']['truncated_tail_bytes']} in a truncated tail)")
    con.print(t)

    b = Table(title="periodic baselines on the same setpoint span")
    for col in ("rate", "frames", "bytes", "B/s", "saving (bytes)"):
        b.add_column(col, justify="right")
    b.add_row("recorded", str(sp["count"]), str(sp["bytes"]), _fmt(sp["bytes_per_s"], ".1f"), "")
    for k, v in rep["baselines"].items():
        b.add_row(f"{k} Hz", str(v["frames"]), str(v["bytes"]), _fmt(v["bytes_per_s"], ".1f"),
                  f"{_fmt(v['saving_bytes_pct'], '.1f')} %")
    con.print(b)

    r = Table(title="radio utilisation, % of capacity (setpoints, all uplink, all downlink, "
              "both directions, periodic baselines)")
    r.add_column("radio", no_wrap=True)
    for col in ("B/s", "setpts", "up", "down", "up+down",
                *(f"{k} Hz" for k in rep["baselines"])):
        r.add_column(col, justify="right")
    for name, v in rep["radios"].items():
        r.add_row(name, _fmt(v["capacity_bytes_per_s"], ".0f"),
                  _fmt(v["setpoint_utilisation_pct"], ".1f"), _fmt(v["uplink_utilisation_pct"], ".1f"),
                  _fmt(v["downlink_utilisation_pct"], ".1f"),
                  _fmt(v.get("link_utilisation_pct"), ".1f"),
                  *(_fmt(x, ".1f") for x in v["baseline_utilisation_pct"].values()))
    con.print(r)

    m = Table(title="frames and bytes per message type")
    for col in ("direction", "message", "frames", "bytes"):
        m.add_column(col, justify="right" if col in ("frames", "bytes") else "left")
    for d in ("uplink", "downlink"):
        for name, v in rep["by_message"][d].items():
            m.add_row(d, name, str(v["frames"]), str(v["bytes"]))
    con.print(m)
    for w in rep["warnings"]:
        con.print(f"[yellow]warning:[/yellow] {w}")


def print_summary(tlog_path: str | Path, console: Any = None) -> dict[str, Any]:
    """For ``companion demo``: compute the report of ``tlog_path`` and print its tables."""
    rep = report(tlog_path)
    print_report(rep, console)
    return rep


# ---------------------------------------------------------------- command line
def parse_radio(text: str) -> tuple[str, float]:
    """``NAME=BYTES_PER_S`` -> (name, capacity); ValueError with a one-line message."""
    name, sep, value = text.partition("=")
    try:
        cap = float(value)
    except ValueError:
        cap = math.nan
    if not sep or not name.strip() or not (math.isfinite(cap) and cap > 0):
        raise ValueError(f"bad --radio {text!r}: expected NAME=BYTES_PER_S with a positive number")
    return name.strip(), cap


def add_linkbudget_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``companion link-budget`` on an argparse subparsers object."""
    p = subparsers.add_parser(
        "link-budget", help="frames, bytes, setpoint rate and radio utilisation of a recorded flight",
        description="Link budget of a recorded flight (.tlog; its .jsonl sidecar is used when "
        "it sits beside it): per direction and message type, setpoints by cause, rates and "
        "intervals, periodic 20/50/250 Hz baselines, radio utilisation.")
    p.add_argument("flight", type=Path, help="FLIGHT.tlog (or a directory holding one)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--radio", action="append", default=[], metavar="NAME=BYTES_PER_S",
                   help="add a radio by name and capacity in bytes per second (repeatable)")
    p.add_argument("--sidecar", type=Path, help="sidecar .jsonl (default: FLIGHT.jsonl if present)")
    p.add_argument("--out", type=Path, help="write interval figures and link_budget.json here")
    p.add_argument("--time-base", choices=("auto", "tlog", "vehicle"), default="auto",
                   help="time of rates and bytes/s: the tlog's stamps, the autopilot's "
                   "time_boot_ms, or auto (vehicle when they differ by over 5%%, e.g. mock --speed)")
    p.set_defaults(func=cmd_linkbudget)
    return p  # type: ignore[no-any-return]


def cmd_linkbudget(args: argparse.Namespace) -> int:
    """Run ``companion link-budget``; returns the exit code (2 on bad input)."""
    try:
        radios = dict(DEFAULT_RADIOS_B_S)
        radios.update(parse_radio(r) for r in args.radio)
        choice = choose_tlog(args.flight)
        if choice.note:
            print(f"companion link-budget: {choice.note}", file=sys.stderr)
        rep = report(choice.path, sidecar=args.sidecar, radios_b_s=radios, out_dir=args.out,
                     time_base=getattr(args, "time_base", "auto"))
    except ValueError as exc:
        print(f"companion link-budget: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(rep))
    else:
        print_report(rep)
    if rep["defects"]["count"]:
        print(f"companion link-budget: warning: {rep['defects']['count']} defect(s) in the tlog, "
              f"{rep['defects']['bad_bytes']} bytes skipped", file=sys.stderr)
    return 0
