"""``compare.py --link NAME``: every method flies through its own fresh radio link emulator.

Issue 13, item 6.  Each method of benchmarks/compare.py gets its own ``companion link-emulator``
child (companion/linkemu/launch.py) of the same profile (configs/links/NAME.toml) and the same
``--seed`` as its mock, between the mock and the client:

* the companion's methods (``event``, ``periodic_*`` ...) fly ``companion demo --link NAME``'s
  flight (``companion.demo.run_demo(link=...)``): without ``--config`` the demo's own choice
  for that link (companion.demo_cli.link_flight_choice: configs/mock_case2_sik.toml and 40 B
  LOCAL_POSITION_NED target reports through a SiK radio, configs/mock_case2_radio.toml and
  FOLLOW_TARGET through a wider link), every config's downlink plan sized to the radio
  (:func:`fit_link`), the periodic rows planned as the event row (:func:`same_plan_as_event`);
  every row's mock sends the same target message;
* the position baseline's mock sends to the emulator's autopilot side and the baseline client
  (benchmarks/position_baseline.py) listens where the emulator delivers the downlink and sends
  to the emulator's companion side (:func:`fly_position_link`), so its setpoints and its
  telemetry share the same radio.

Both directions are counted as the emulator carried them (its report, printed on SIGTERM):

* ``link_up_bytes_per_s``, ``link_down_bytes_per_s``: ``carried_bytes`` per direction over the
  emulator's run ``duration_s`` (its own clock: wall seconds from bind to stop, so connection,
  take-off, tracking and landing, or up to the supervisor's trip and the client's exit);
* ``link_share`` = (uplink + downlink carried bytes) / (``capacity_bytes_s`` x ``duration_s``).
  Half duplex (SiK, WiFi): one air channel for both directions, so this is the share of the
  shared air time the bytes needed.  Full duplex: each direction has its own ``capacity_bytes_s``,
  so we divide by both channels together, 2 x ``capacity_bytes_s`` x ``duration_s``
  (``link_share_divisor`` says which); ``link_busier_share`` is then the busier direction alone.
  ``capacity_bytes_s`` = 0 (unlimited) gives None.
* ``link_share_track``: the same ratio over the tracking window only, from the client's own tlog
  (downlink: what it received, i.e. what the emulator delivered; uplink: what it sent, i.e.
  what it offered the emulator, before the radio's drops), on the wall clock of that window.

The issue's judgement (:func:`judge`): of the rows that track within 10 cm (flight ok, landed,
``rmse_ep_m`` <= 0.10 m), the event-triggered row must use the least ``link_share``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

TRACK_WITHIN_M = 0.10  # the "track within 10 cm": rmse_ep_m at most this, m
RADIO_SYSID = 51  # RADIO_STATUS comes from the companion's own radio (not over the air)


def link_metrics(rep: dict[str, Any] | None) -> dict[str, Any]:
    """The row's link columns from one emulator report (None where there is none)."""
    row: dict[str, Any] = {"link_up_bytes_per_s": None, "link_down_bytes_per_s": None,
                           "link_share": None, "link_busier_share": None,
                           "link_share_divisor": None, "link_air_share": None,
                           "link_window_s": None, "link_dropped": None,
                           "link_mean_delay_ms": None}
    if not rep:
        return row
    t_s = float(rep.get("duration_s") or 0.0)
    cap = float(rep.get("capacity_bytes_s") or 0.0)
    up, down = rep["uplink"], rep["downlink"]
    row["link_window_s"] = t_s
    row["link_air_share"] = rep.get("air_share")
    row["link_dropped"] = {"uplink": up["dropped"], "downlink": down["dropped"]}
    row["link_mean_delay_ms"] = {"uplink": up["mean_delay_ms"], "downlink": down["mean_delay_ms"]}
    row["link_carried"] = {"uplink": [up["carried"], up["received"]],
                           "downlink": [down["carried"], down["received"]]}
    if t_s <= 0:
        return row
    row["link_up_bytes_per_s"] = up["carried_bytes"] / t_s
    row["link_down_bytes_per_s"] = down["carried_bytes"] / t_s
    row.update(share_of(row["link_up_bytes_per_s"], row["link_down_bytes_per_s"], cap,
                        str(rep.get("duplex"))))
    return row


def link_columns(rep: dict[str, Any] | None, tlog: Path | None, t0_s: float | None,
                 t1_s: float | None) -> dict[str, Any]:
    """A flight's link columns: its emulator's report, and the tracking window's share."""
    cols = link_metrics(rep)
    cols["link_emulator"] = rep
    if rep and tlog is not None and t0_s is not None and t1_s is not None:
        try:
            cols.update(share_in_track_window(tlog, t0_s, t1_s,
                                              float(rep.get("capacity_bytes_s") or 0.0),
                                              str(rep.get("duplex"))))
        except (ValueError, OSError) as exc:
            cols["link_share_track_error"] = str(exc)
    return cols


def share_of(up_b_s: float, down_b_s: float, capacity_b_s: float, duplex: str) -> dict[str, Any]:
    """``link_share``, ``link_busier_share`` and what was divided by (see the module docstring)."""
    if not capacity_b_s > 0:
        return {"link_share": None, "link_busier_share": None,
                "link_share_divisor": "unlimited capacity: no share"}
    if duplex == "half":
        return {"link_share": (up_b_s + down_b_s) / capacity_b_s,
                "link_busier_share": max(up_b_s, down_b_s) / capacity_b_s,
                "link_share_divisor": "capacity (half duplex: one shared air channel)"}
    return {"link_share": (up_b_s + down_b_s) / (2.0 * capacity_b_s),
            "link_busier_share": max(up_b_s, down_b_s) / capacity_b_s,
            "link_share_divisor": "2 x capacity (full duplex: one channel per direction)"}


def share_in_track_window(tlog: Path, t0_s: float, t1_s: float, capacity_b_s: float,
                          duplex: str) -> dict[str, Any]:
    """Bytes each way in the client's tlog during [t0_s, t1_s] (autopilot time), per wall
    second of that window, and their share (:func:`share_of`); RADIO_STATUS left out."""
    from flight_files import CLIENT_IDS, autopilot_clock  # benchmarks/ is the script's folder

    scan, wall_us, veh_s = autopilot_clock(tlog)
    wall_s = wall_us / 1e6
    w0, w1 = np.interp([t0_s, t1_s], veh_s, wall_s)  # the window on the tlog's wall clock
    t_all = scan.t_us.astype(np.float64) / 1e6
    inside = (t_all >= w0) & (t_all <= w1) & (scan.sysid != RADIO_SYSID)
    mine = (scan.sysid == CLIENT_IDS[0]) & (scan.compid == CLIENT_IDS[1])
    span = float(w1 - w0)
    if not span > 0:
        return {"link_share_track": None, "link_track_wall_s": span}
    up = float(scan.frame_len_bytes[inside & mine].sum()) / span
    down = float(scan.frame_len_bytes[inside & ~mine].sum()) / span
    s = share_of(up, down, capacity_b_s, duplex)
    return {"link_share_track": s["link_share"], "link_track_up_bytes_per_s": up,
            "link_track_down_bytes_per_s": down, "link_track_wall_s": span}


def fit_link(link: str, cfg: Any, target_message: str) -> Any:
    """``cfg`` as ``companion demo --link`` flies it: with a downlink plan ([link] max_share
    below 1) and no capacity of its own, the radio's capacity and the target's reports
    (``target_message`` at 20 Hz) on the same link (companion.demo_cli.demo_flight_for_link)."""
    from companion.demo_cli import demo_flight_for_link

    return demo_flight_for_link(link, cfg, target_message)[0]


def same_plan_as_event(cfg: Any) -> Any:
    """A periodic row through a radio gets the event row's downlink plan: the uplink reserved for
    the event-triggered rate (companion.link.downlink.reserved_setpoints_hz), not its own
    stream, so every companion row asks for the same telemetry at the same rate and differs
    only by its setpoints (their bytes are then what the row adds to the link share); planned
    for its own stream, periodic_20 would not fit 60 % of a SiK radio at all."""
    from companion.config import replace_section
    from companion.link.downlink import reserved_setpoints_hz

    if cfg.trigger.transmit != "periodic" or cfg.link.uplink_setpoints_hz > 0:
        return cfg
    return replace_section(cfg, "link",
                           uplink_setpoints_hz=reserved_setpoints_hz("event", 0.0, 0.0))


def fly_position_link(link: str, seed: int, mock_extra: list[str], fly_kw: dict[str, Any],
                      duration_s: float, tlog: Path) -> tuple[Any, Any, str, dict[str, Any] | None]:
    """The position baseline through a fresh emulator: returns (result, mock, its stderr,
    the emulator's report).  The mock sends to the emulator's autopilot side; the client
    listens where the emulator delivers and sends to the emulator's companion side."""
    from position_baseline import fly

    from companion.demo import _link_ports, _start_link, mock_data_rate_args
    from sitl_mock.launch import start_mock

    ports = _link_ports()  # (where the mock sends: the emulator, where the client listens)
    mock = start_mock(*mock_extra, "--onboard-remote", f"127.0.0.1:{ports[0]}",
                      *mock_data_rate_args(link))  # PX4's MAV_X_RATE there, as the demo's rows
    emulator = None
    report = None
    try:
        emulator = _start_link(link, mock.onboard_port, ports, seed)
        res = fly(ports[1], emulator.listen_port, duration_s, tlog, **fly_kw)
    finally:
        report = emulator.stop() if emulator is not None else None
        _, err = mock.stop()
    return res, mock, err, report


def judge(results: dict[str, dict[str, Any]], event: str = "event") -> dict[str, Any]:
    """Which rows track within 10 cm, and whether ``event`` uses the least link share of them
    (computed from the rows; False with the reason when it cannot be said)."""
    tracking = [n for n, r in results.items()
                if r.get("ok") and _num(r.get("rmse_ep_m")) and r["rmse_ep_m"] <= TRACK_WITHIN_M]
    shares = {n: results[n]["link_share"] for n in tracking if _num(results[n].get("link_share"))}
    out: dict[str, Any] = {"track_within_m": TRACK_WITHIN_M, "tracking_rows": tracking,
                           "least_share_row": min(shares, key=shares.__getitem__) if shares else None,
                           "event_least_share": False}
    if event not in results:
        out["why"] = f"no {event} row in this run"
    elif event not in tracking:
        r = results[event]
        out["why"] = (f"the {event} row does not track within {TRACK_WITHIN_M * 100:g} cm "
                      f"(ok {bool(r.get('ok'))}, rmse_ep_m {r.get('rmse_ep_m')}: {r.get('reason')})")
    elif event not in shares:
        out["why"] = f"the {event} row has no link share (unlimited capacity?)"
    else:
        least = out["least_share_row"]
        out["event_least_share"] = least == event or shares[least] >= shares[event]
        out["why"] = (f"{event} share {shares[event]:.4f}; least of the tracking rows: "
                      f"{least} {shares[least]:.4f}")
    return out


def _num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def table_columns() -> tuple[str, ...]:
    return ("tracked s", "link up B/s", "link down B/s", "link share", "share track",
            "drops up/down")


def table_cells(r: dict[str, Any]) -> list[str]:
    def f(x: Any, spec: str) -> str:
        return format(x, spec) if _num(x) else "-"

    def pct(x: Any) -> str:
        return f(x * 100.0 if _num(x) else None, ".2f") + " %"

    drops = r.get("link_dropped")
    d = ("-" if not drops else
         f"{sum(drops['uplink'].values())}/{sum(drops['downlink'].values())}")
    return [f(r.get("tracking_s"), ".1f"), f(r.get("link_up_bytes_per_s"), ".0f"), f(r.get("link_down_bytes_per_s"), ".0f"),
            pct(r.get("link_share")), pct(r.get("link_share_track")), d]


def judgement_lines(j: dict[str, Any]) -> list[str]:
    rows = ", ".join(j["tracking_rows"]) or "none"
    verdict = "yes" if j["event_least_share"] else "NO"
    return [f"rows that track within {j['track_within_m'] * 100:g} cm (landed, rmse_ep_m <= "
            f"{j['track_within_m']:g} m): {rows}",
            f"event row uses the least link share of them: {verdict} ({j.get('why')})"]


def summary_lines(results: dict[str, dict[str, Any]], j: dict[str, Any]) -> list[str]:
    """What the link columns mean for this run's profile, then the judgement."""
    rep = next((r["link_emulator"] for r in results.values() if r.get("link_emulator")), None)
    out = []
    if rep:
        half = rep["duplex"] == "half"
        out.append(f"link {rep['profile']}: {rep['duplex']} duplex, capacity "
                   f"{rep['capacity_bytes_s']:g} B/s. link up/down B/s = bytes the emulator "
                   "carried / its whole run (wall s: connection, take-off, tracking, landing "
                   "or a trip); link share = (up + down) / "
                   + ("capacity (one shared air channel)" if half else
                      "(2 x capacity) (full duplex: one channel per direction)")
                   + "; share track = the same over the tracking window from the client's tlog "
                   "(uplink as offered, downlink as delivered); drops = datagrams the emulator "
                   "dropped (queue + loss + burst); tracked s = autopilot seconds between the "
                   "first and last tracking step (- : it never tracked)")
    return out + judgement_lines(j)
