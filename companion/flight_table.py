"""The table `companion run` and `companion demo` print at the end (issue 14 item 5).

Each figure is named by what it is measured against, with its ``--json`` key; the error against
the mock's true target comes first when the truth is known.
"""

from __future__ import annotations

from typing import Any

# the flight table: (JSON key, what the figure is, with its unit); rows of missing keys are left out
FLIGHT_FIGURES = (
    ("reason", "how it ended"),
    ("rmse_true_ep_m", "error vs true target, RMS, m"),
    ("max_true_ep_m", "error vs true target, max, m"),
    ("rmse_true_ref_m", "of it: reference vs true target, RMS, m"),
    ("rmse_true_follow_m", "of it: true vehicle vs reference, RMS, m"),
    ("rmse_ep_m", "error vs filtered reference, RMS, m"),
    ("max_ep_m", "error vs filtered reference, max, m"),
    ("tracking_s", "tracking time (autopilot), s"),
    ("setpoints_sent", "setpoints sent (all causes)"),
    ("setpoints_per_s", "setpoints/s while tracking"),
    ("sent_by_cause", "setpoints sent by cause"),
    ("bytes_sent", "bytes sent (all frames), B"),
    ("setpoint_bytes", "setpoint bytes, B"),
    ("offboard_failsafes", "OFFBOARD failsafes"),
    ("landed", "landed and disarmed"),
    ("latency_us", "state -> setpoint latency, us"),
    ("uplink_bytes_per_s", "uplink (companion -> autopilot), B/s"),
    ("downlink_bytes_per_s", "downlink (autopilot -> companion), B/s"),
    ("link_share", "share of the link's capacity, both directions"),
    ("link_delay_ms", "one-way delay (TIMESYNC estimate), ms"),
    ("rtt_ms", "round trip (TIMESYNC), ms"),
    ("clock_offset_s", "autopilot clock offset, s"),
    ("resends", "setpoints re-sent (no ATTITUDE_TARGET echo)"),
    ("tlog", "flight log"),
)


TRUTH_KEYS = ("rmse_true_ep_m", "max_true_ep_m", "rmse_true_ref_m", "rmse_true_follow_m")


def flight_rows(summary: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(figure, value, JSON key) for the table of run / demo.

    The true error (against the mock's ground truth) is shown when the truth is known, first;
    a figure the run could not know (``None`` true error, e.g. on a real vehicle) is left out
    instead of printed as "None", except the companion's own error, which is always shown."""
    rows = []
    for key, label in FLIGHT_FIGURES:
        if key not in summary:
            continue
        value = summary[key]
        if value is None and key in TRUTH_KEYS:
            continue
        if isinstance(value, float):
            value = f"{value:.6g}"
        elif isinstance(value, dict):
            value = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                              for k, v in value.items())
        rows.append((label, str(value), key))
    return rows


def print_flight(summary: dict[str, Any], title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    rows = flight_rows(summary)
    caption = ["filtered reference: the target's reports as the companion conditioned them"]
    if any(key == "rmse_true_ep_m" for _, _, key in rows):
        caption.insert(0, "true target: the mock's noise-free target (its ground truth)")
    table = Table(title=title, caption="; ".join(caption))
    table.add_column("figure")
    table.add_column("value", justify="right")
    table.add_column("--json key", style="dim")
    for row in rows:
        table.add_row(*row)
    Console(stderr=False).print(table)
