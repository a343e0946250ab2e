"""benchmarks/compare.py's ratios against the position baseline and its printed table.

Split out of compare.py (one responsibility each): the flights and their metrics there, what is
derived from the rows and how they are shown here.  compare_px4.py shares ``fmt`` and ``ratio``.
"""

from __future__ import annotations

import math
import os
from typing import Any


def ratio(a: Any, b: Any) -> float | None:
    """a / b when both are numbers and the quotient is finite, else None."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b and math.isfinite(a / b):
        return float(a / b)
    return None


def add_ratios(results: dict[str, dict[str, Any]], baseline: str) -> dict[str, Any]:
    """Per method, bytes/s and RMSE over the baseline's (position_20); and the issue's headline
    figures."""
    base = results.get(baseline, {})
    for row in results.values():
        row["bytes_per_s_ratio_vs_position_20"] = ratio(row.get("bytes_per_s"), base.get("bytes_per_s"))
        row["rmse_ratio_vs_position_20"] = ratio(row.get("rmse_ep_m"), base.get("rmse_ep_m"))
    ev = results.get("event", {})
    p250 = results.get("periodic_250", {})
    head: dict[str, Any] = {
        "position_20_bytes_over_event": ratio(base.get("bytes_per_s"), ev.get("bytes_per_s")),
        "periodic_250_bytes_over_event": ratio(p250.get("bytes_per_s"), ev.get("bytes_per_s")),
        "event_rmse_over_position_20": ratio(ev.get("rmse_ep_m"), base.get("rmse_ep_m")),
    }
    checks = {}
    if head["position_20_bytes_over_event"] is not None:
        checks["event_4x_fewer_bytes_than_position_20"] = head["position_20_bytes_over_event"] >= 4.0
    if head["periodic_250_bytes_over_event"] is not None:
        checks["event_10x_fewer_bytes_than_periodic_250"] = head["periodic_250_bytes_over_event"] >= 10.0
    if head["event_rmse_over_position_20"] is not None:
        checks["event_rmse_no_worse_than_position_20"] = head["event_rmse_over_position_20"] <= 1.0
    head["done_when"] = checks
    return head


def fmt(x: Any, spec: str) -> str:
    """``x`` formatted by ``spec`` when it is a number, else a dash."""
    return format(x, spec) if isinstance(x, (int, float)) and not isinstance(x, bool) else "-"


def print_table(results: dict[str, dict[str, Any]], head: dict[str, Any], args: Any,
                settle_s: float) -> None:
    """The rich table of compare.py's rows, its headline ratios and, with --link, the radio's
    judgement."""
    import compare_link
    from rich.console import Console
    from rich.table import Table

    over = f" through link-emulator --profile {args.link}" if args.link else ""
    t = Table(title=f"Case 2 against sitl_mock{over}: --duration {args.duration:g} --speed "
                    f"{args.speed:g} --seed {args.seed} (target 20 Hz, 5 mm noise; metrics vs the "
                    f"true target, tracking start + {settle_s:g} s .. end)")
    cols = ["method", "ok", "rmse_ep_m", "max_ep_m", "setpoints/s", "setpoint B/s",
            "uplink B/s", "share 57600", "B/s vs pos_20", "RMSE vs pos_20", "speed"]
    if args.link:
        cols += compare_link.table_columns()
    for col in cols:
        t.add_column(col, justify="left" if col == "method" else "right")
    for name, r in results.items():
        share = r.get("share_57600")
        extra = compare_link.table_cells(r) if args.link else []
        t.add_row(name, "yes" if r.get("ok") else "NO", fmt(r.get("rmse_ep_m"), ".4f"),
                  fmt(r.get("max_ep_m"), ".4f"), fmt(r.get("setpoints_per_s"), ".1f"),
                  fmt(r.get("bytes_per_s"), ".0f"), fmt(r.get("uplink_bytes_per_s"), ".0f"),
                  fmt(share * 100 if isinstance(share, float) else None, ".1f") + " %",
                  fmt(r.get("bytes_per_s_ratio_vs_position_20"), ".3f"),
                  fmt(r.get("rmse_ratio_vs_position_20"), ".3f"),
                  fmt(r.get("speed_measured"), ".2f"), *extra)
    con = Console(width=240 if args.link else 200)
    con.print(t)
    for name, r in results.items():
        if not r.get("ok"):
            con.print(f"[bold]{name}[/]: {r.get('reason')}")
    con.print("headline: position_20 B/s / event B/s = "
              f"{fmt(head['position_20_bytes_over_event'], '.2f')}; periodic_250 B/s / event B/s = "
              f"{fmt(head['periodic_250_bytes_over_event'], '.2f')}; event RMSE / position_20 RMSE = "
              f"{fmt(head['event_rmse_over_position_20'], '.3f')}; done-when checks: {head['done_when']}")
    if args.link:
        for line in compare_link.summary_lines(results, head["link_judgement"]):
            con.print(line)
    con.print("load average (1, 5, 15 min) at the start: "
              + ", ".join(f"{x:.2f}" for x in args.load_start) + "; at the end: "
              + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
