"""Replay a recorded flight: the paper's figures, a re-stream onto UDP, and a verify hook.

``companion replay FLIGHT`` (FLIGHT = a ``.tlog`` or the directory holding it, with the
recorder's ``.jsonl`` sidecar beside it and, for a flight against the mock, its
``*truth*.jsonl`` ground-truth file):

* ``--out DIR``: the figure set of :mod:`companion.plots` from the sidecar's step records
  (and the mock's true disturbance m*d) plus ``summary.md`` embedding them. A figure whose
  data is absent is skipped and the summary says so.
* ``--to URL --speed N``: every recorded frame sent (one UDP datagram each, or written whole to
  a TCP server or a serial port: companion/io/url.py), with the recorded timing divided by N,
  so QGroundControl or MAVProxy can watch the flight again. Frames that would make a vehicle
  act (commands, setpoints, mode, parameter and mission writes: see :data:`COMMAND_MESSAGES`)
  are held back unless ``--allow-commands``: aimed at an autopilot port by mistake, a replay
  re-sent the recorded arm and OFFBOARD commands and the vehicle took off (issue 14 item 3).
* ``--verify``: recorded SET_ATTITUDE_TARGET instants and values against those re-computed by
  a pluggable ``rerun(inputs)``; see :mod:`companion.flightlog.replay_verify` (re-exported here).

Only :func:`cmd_replay` touches a socket or a port; the rest takes arrays, files and callables.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.flightlog.linkbudget import setpoint_indices
from companion.flightlog.replay_truth import nominal_mass_kg, replay_disturbance, truth_at_steps
from companion.flightlog.replay_verify import (
    FlightInputs,
    Mismatch,
    Rerun,
    Setpoint,
    VerifyResult,
    compare_setpoints,
    default_rerun,
    load_inputs,
    verify,
    wire_setpoints,
)
from companion.flightlog.sidecar import Sidecar, read_sidecar, sidecar_path_for
from companion.flightlog.tlog import TlogScan, choose_tlog, message_name, require_frames, scan_tlog
from companion.io.url import OPTION_HELP, LinkUrl

__all__ = [
    "FlightInputs", "Mismatch", "ReplayFigures", "Rerun", "Setpoint", "VerifyResult",
    "COMMAND_MESSAGES", "add_replay_parser", "cmd_replay", "command_mask", "compare_setpoints",
    "default_rerun", "find_truth", "load_inputs", "replay_target", "restream", "verify",
    "wire_setpoints", "write_replay",
]

# Names the step signals may carry (the recorder stores whatever the flight loop passes).
SIGNAL_KEYS: dict[str, tuple[str, ...]] = {
    "p": ("p_ned_m", "p", "pos_ned_m"),
    "p_d": ("p_d_ned_m", "p_d", "p_ref_ned_m", "p_target_ned_m"),
    "e_p": ("e_p_m", "e_p"),
    "thrust": ("thrust_n", "T", "thrust"),
    "omega": ("omega_frd_rad_s", "Omega", "omega"),
    "theta_norm": ("theta_norm", "Theta_norm", "theta_hat_norm"),
    "d_hat": ("d_hat_n", "D_hat", "d_hat"),
    "varpi_theta": ("varpi_theta_n",),  # the fuzzy term Theta_hat^T varpi (23), N
}
FIGURE_NEEDS: dict[str, tuple[str, ...]] = {  # figure file of companion.plots -> signals it needs
    "fig_path_3d.png": ("p", "p_d"),
    "fig_ep.png": ("e_p",),
    "fig_thrust.png": ("thrust",),
    "fig_omega.png": ("omega",),
    "fig_theta_norm.png": ("theta_norm",),
    "fig_disturbance.png": ("d_hat",),
    "fig_intervals.png": ("tx",),
}


def find_truth(tlog: Path) -> Path | None:
    """The mock's ground truth beside the tlog: ``*truth*.jsonl``, same stem preferred."""
    cands = sorted(tlog.parent.glob("*truth*.jsonl"))
    same = [c for c in cands if c.name.startswith(tlog.stem)]
    pick = same or cands
    return pick[0] if pick else None


def _signal(sig: dict[str, Any], name: str) -> Any:
    for key in SIGNAL_KEYS[name]:
        if sig.get(key) is not None:
            return sig[key]
    return None


def _column(steps: Sequence[dict[str, Any]], name: str, width: int) -> np.ndarray | None:
    """Signal ``name`` of every step as shape (n,) or (n, 3), NaN where a step lacks it."""
    vals = [_signal(s.get("signals") or {}, name) for s in steps]
    if all(v is None for v in vals):
        return None
    out = np.full((len(steps), width), np.nan)
    for i, v in enumerate(vals):
        try:
            arr = np.asarray(v, dtype=float).ravel() if v is not None else None
        except (TypeError, ValueError):
            continue
        if arr is None:
            continue
        if name == "theta_norm" and arr.size > 1:
            arr = np.array([np.linalg.norm(arr)])
        if arr.size == width:
            out[i] = arr
    if np.isnan(out).all():
        return None
    return out[:, 0] if width == 1 else out


@dataclass(frozen=True, slots=True)
class ReplayFigures:
    """What ``--out`` wrote: figure paths, the summary page, what was skipped and why, and the
    time series the figures were drawn from (None without step records)."""

    figures: tuple[Path, ...]
    summary: Path
    skipped: tuple[str, ...]
    series: Any = None  # companion.plots.Series


def _time_axes(steps: Sequence[dict[str, Any]], tx_unix_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step times (shape (n,)) and setpoint times (shape (k,)) on one axis, in seconds.

    The steps' own ``t_s`` (autopilot time) when every step has one; the tlog's wall stamps
    are mapped onto it through the steps' wall time ``t`` (so a mock run at --speed N is
    drawn on vehicle time). Otherwise wall time from the first step.
    """
    def num(s: dict[str, Any], key: str) -> float:
        v = s.get(key)
        return float(v) if isinstance(v, (int, float)) else math.nan

    wall = np.array([num(s, "t") for s in steps])
    t_own = np.array([num(s, "t_s") for s in steps])
    wall_ok = wall.size > 1 and not np.isnan(wall).any() and bool(np.all(np.diff(wall) >= 0))
    if steps and not np.isnan(t_own).any():
        if wall_ok:
            return t_own, np.interp(tx_unix_s, wall, t_own)
        return t_own, tx_unix_s - (tx_unix_s[0] if tx_unix_s.size else 0.0) + t_own[0]
    origin = wall[0] if wall.size and not np.isnan(wall[0]) else (tx_unix_s[0] if tx_unix_s.size else 0.0)
    return wall - origin, tx_unix_s - origin


def _filled(col: np.ndarray | None, n: int, width: int) -> np.ndarray:
    """``col`` or NaNs of shape (n,) / (n, 3): companion.plots draws nothing for NaN."""
    if col is not None:
        return col
    return np.full((n, 3), np.nan) if width == 3 else np.full(n, np.nan)


def write_replay(tlog: Path, out: Path, truth: Path | None = None,
                 side: Sidecar | None = None, scan: TlogScan | None = None) -> ReplayFigures:
    """The paper's figures of a recorded flight and ``summary.md`` into ``out``."""
    import warnings

    from companion.flightlog.linkbudget import analyse, decided_times_s, write_interval_figures
    from companion.plots import Series, write_figures

    scan = scan if scan is not None else scan_tlog(tlog)
    if side is None and (sp := sidecar_path_for(tlog)) is not None:
        side = read_sidecar(sp)
    steps = side.steps if side is not None else ()
    rep = analyse(scan, side)
    tx_unix_s = np.sort(scan.t_us[setpoint_indices(scan, side)]) / 1e6
    skipped: list[str] = []
    if side is None:
        skipped.append("no sidecar: no step records, only the inter-event intervals")
    t_s, tx_t_s = _time_axes(steps, tx_unix_s)
    decided = decided_times_s(side)
    if decided is not None and decided.size == tx_t_s.size:
        tx_t_s = decided  # the flight core's own instants (autopilot time), exact
    widths = {name: 1 if name in ("thrust", "theta_norm") else 3 for name in SIGNAL_KEYS}
    cols = {name: _column(steps, name, w) for name, w in widths.items()} if steps else {}
    if cols and cols["e_p"] is None and cols["p"] is not None and cols["p_d"] is not None:
        cols["e_p"] = cols["p"] - cols["p_d"]
    d_true = d_ext = None
    d_label = ""
    truth_note = "no truth file: true D not drawn"
    if truth is not None and steps:
        tr, why = truth_at_steps(truth, t_s)
        truth_note = why
        if tr is not None:
            d_true, d_ext, d_label, note = replay_disturbance(tr, nominal_mass_kg(side),
                                                              cols.get("varpi_theta"))
            truth_note = f"{note}, from {truth.name}"
    present = {k for k, v in cols.items() if v is not None}
    if tx_t_s.size > 1:
        present.add("tx")
    if d_true is not None:
        present.add("d_hat")  # the disturbance figure has something to show
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    series = None
    if steps:
        n = len(steps)
        f = {name: _filled(cols[name], n, w) for name, w in widths.items()}
        series = Series(t_s=t_s, p_ned_m=f["p"], p_d_ned_m=f["p_d"], e_p_m=f["e_p"],
                        thrust_n=f["thrust"], omega_frd_rad_s=f["omega"], theta_norm=f["theta_norm"],
                        d_hat_n=f["d_hat"], d_true_n=d_true, tx_t_s=tx_t_s,
                        d_true_label=d_label or "true D", d_external_n=d_ext)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # all-NaN axes of absent signals
            written = write_figures(series, out, tlog.stem)
        for p in written:
            missing = [k for k in FIGURE_NEEDS.get(p.name, ()) if k not in present]
            if missing:
                p.unlink(missing_ok=True)
                skipped.append(f"{p.name}: no {', '.join(missing)} in the step records")
            else:
                paths.append(p)
    elif tx_t_s.size > 1:
        paths.append(write_interval_figures(tx_t_s - tx_t_s[0], out, tlog.stem)[0])
    else:
        skipped.append("fewer than two setpoints: no interval figure")
    if steps and d_true is None:
        skipped.append(truth_note)
    summary = out / "summary.md"
    summary.write_text(_summary_md(tlog, rep, cols, t_s, paths, skipped, truth_note if d_true is not None else ""),
                       encoding="utf-8")
    return ReplayFigures(tuple(paths), summary, tuple(skipped), series)


def _summary_md(tlog: Path, rep: dict[str, Any], cols: dict[str, Any], t_s: np.ndarray,
                paths: list[Path], skipped: list[str], truth_note: str) -> str:
    sp, iv = rep["setpoints"], rep["interval_s"]
    def fmt(v: float | None, spec: str = ".4g") -> str:
        return "-" if v is None else format(v, spec)

    causes = ", ".join(f"{k} {v}" for k, v in sp["by_cause"].items()) or "-"
    rate = rep["setpoint_rate_hz"]
    ivs = " / ".join(fmt(iv[k], ".4f") for k in ("min", "median", "p95", "max"))
    lines = [f"# Flight {tlog.stem}", "", f"tlog `{tlog}`", "", "| what | value |", "|---|---|",
             f"| duration ({rep['time_base']} clock) | {rep['duration_s']:.2f} s |",
             f"| control steps | {len(t_s)} |",
             f"| setpoints | {sp['count']} ({sp['bytes']} B); by cause: {causes} |",
             f"| setpoint rate mean / peak 1 s | {fmt(rate['mean'])} / {fmt(rate['peak_1s'])} Hz |",
             f"| interval min / median / p95 / max | {ivs} s |",
             f"| saving vs 20 Hz periodic | {fmt(rep['baselines']['20']['saving_bytes_pct'], '.1f')} % |"]
    e_p = cols.get("e_p") if cols else None
    if e_p is not None and np.isfinite(e_p).any():
        norm = np.linalg.norm(e_p, axis=1)
        lines.append(f"| tracking error rms / max of norm(e_p) | {np.sqrt(np.nanmean(norm**2)):.4g} / "
                     f"{np.nanmax(norm):.4g} m |")
    if truth_note:
        lines.append(f"| disturbance | {truth_note} |")
    lines.append("")
    for p in paths:
        lines += [f"![{p.stem}]({p.name})", ""]
    if skipped:
        lines += ["Skipped:", ""] + [f"- {s}" for s in skipped] + [""]
    return "\n".join(lines)


# ---------------------------------------------------------------- re-stream
# Messages that ask a vehicle to do something; replay --to holds them back unless told otherwise.
# SET_* (SET_MODE, SET_ATTITUDE_TARGET, SET_POSITION_TARGET_*, SET_HOME_POSITION, ...) and
# COMMAND_* except COMMAND_ACK (an answer) are matched by prefix; the rest by name.
COMMAND_PREFIXES = ("SET_", "COMMAND_")
COMMAND_MESSAGES = frozenset({
    "PARAM_SET", "PARAM_EXT_SET", "PARAM_MAP_RC",  # parameter writes
    "MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT", "MISSION_WRITE_PARTIAL_LIST",  # mission upload / change
    "MANUAL_CONTROL", "MANUAL_SETPOINT", "RC_CHANNELS_OVERRIDE",  # stick input
    "REQUEST_DATA_STREAM", "GPS_INJECT_DATA", "LOG_ERASE", "FILE_TRANSFER_PROTOCOL",
})
NOT_COMMANDS = frozenset({"COMMAND_ACK"})


def is_command_message(name: str) -> bool:
    """True for a MAVLink message name that makes a receiving vehicle act."""
    if name in NOT_COMMANDS:
        return False
    return name.startswith(COMMAND_PREFIXES) or name in COMMAND_MESSAGES


def command_mask(scan: TlogScan) -> np.ndarray:
    """Boolean mask of shape (n_frames,): True for frames :func:`is_command_message` holds back."""
    ids = np.unique(scan.msgid)
    bad = [int(i) for i in ids if is_command_message(message_name(int(i)))]
    return np.isin(scan.msgid, bad)


def _held_back_note(scan: TlogScan, held: np.ndarray) -> str:
    """One line: how many frames were held back, by message, and how to send them."""
    names, counts = np.unique(scan.msgid[held], return_counts=True)
    order = np.argsort(-counts, kind="stable")
    parts = ", ".join(f"{message_name(int(names[k]))} {int(counts[k])}" for k in order)
    return (f"replay: held back {int(held.sum())} command/setpoint frames ({parts}); "
            "--allow-commands sends them too")


def restream(frames: Sequence[tuple[int, bytes]], send: Callable[[bytes], object], *,
             speed: float = 1.0, clock: Callable[[], float] = time.monotonic,
             sleep: Callable[[float], object] = time.sleep) -> int:
    """Send ``(t_us, frame)`` records in order, frame k at (t_k - t_0) / speed after the start.

    Deadlines are absolute (from ``clock``), so sleeping late never accumulates drift.
    Returns the number of frames sent.
    """
    if not speed > 0:
        raise ValueError(f"--speed must be > 0, got {speed}")
    if not frames:
        return 0
    start = clock()
    t0_us = frames[0][0]
    for t_us, frame in frames:
        wait_s = start + (t_us - t0_us) / 1e6 / speed - clock()
        if wait_s > 0:
            sleep(wait_s)
        send(frame)
    return len(frames)


def replay_target(url: str) -> LinkUrl:
    """Where ``--to`` sends: udpout (``udp:HOST:PORT`` too), tcp or serial; ValueError (one line)
    for the listening forms (replay only sends) or a malformed URL."""
    from companion.io.url import parse_link_url

    return parse_link_url(url, "replay", "--to")


# ---------------------------------------------------------------- command line
def add_replay_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``companion replay`` on an argparse subparsers object."""
    p = subparsers.add_parser(
        "replay", help="figures, UDP re-stream or verification of a recorded flight",
        description="Replay a recorded flight (.tlog with its .jsonl sidecar; a *truth*.jsonl "
        "beside it adds the mock's true disturbance).")
    p.add_argument("flight", type=Path, help="FLIGHT.tlog (or a directory holding one)")
    p.add_argument("--out", type=Path, help="write the paper's figures and summary.md here")
    p.add_argument("--truth", type=Path, help="the mock's truth file (default: *truth*.jsonl beside)")
    p.add_argument("--to", metavar="URL", help=OPTION_HELP["replay"])
    p.add_argument("--speed", type=float, default=1.0, help="time scale of --to (2: twice as fast)")
    p.add_argument("--allow-commands", action="store_true",
                   help="with --to: also send the recorded commands, setpoints and mode changes "
                   "(COMMAND_LONG/INT, SET_*, PARAM_SET, ...), which a vehicle would obey; "
                   "held back by default")
    p.add_argument("--verify", action="store_true", help="re-run the inputs, compare setpoints")
    p.set_defaults(func=cmd_replay)
    return p  # type: ignore[no-any-return]


def cmd_replay(args: argparse.Namespace, *, rerun: Rerun | None = None) -> int:
    """Run ``companion replay``; 0 ok, 1 verify mismatch, 2 bad input or unavailable."""
    try:
        if not (args.out or args.to or args.verify):
            raise ValueError("nothing to do: give --out DIR, --to URL and/or --verify")
        target = replay_target(args.to) if args.to else None  # a bad URL: refused first
        choice = choose_tlog(args.flight)
        if choice.note:
            print(f"replay: {choice.note}", file=sys.stderr)
        tlog = choice.path
        scan = scan_tlog(tlog)
        require_frames(scan, tlog)
        code = 0
        if args.out:
            truth = args.truth if args.truth is not None else find_truth(tlog)
            if truth is not None and not truth.is_file():
                raise ValueError(f"no such truth file: {truth}")
            res = write_replay(tlog, args.out, truth, scan=scan)
            print(f"replay: {len(res.figures)} figures and {res.summary}")
            for s in res.skipped:
                print(f"replay: skipped {s}")
        if target is not None:
            from companion.io.sender import open_sender

            held = (np.zeros(scan.n_frames, dtype=bool) if args.allow_commands
                    else command_mask(scan))
            if held.any():
                print(_held_back_note(scan, held))
            frames = [(int(scan.t_us[i]), scan.frame(i)) for i in np.flatnonzero(~held)]
            with open_sender(target) as sender:
                n = restream(frames, sender.send, speed=args.speed)
            print(f"replay: sent {n} frames to {target}")
        if args.verify:
            try:
                result = verify(tlog, rerun)
            except NotImplementedError as exc:
                print(f"companion replay: {exc}", file=sys.stderr)
                return 2
            print(result.describe())
            code = 0 if result.ok else 1
        return code
    except (ValueError, OSError) as exc:
        print(f"companion replay: error: {exc}", file=sys.stderr)
        return 2
