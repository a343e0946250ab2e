"""``companion demo``: the built-in mock PX4 and its target on free loopback ports, flown by
exactly the code of ``companion run`` (:func:`companion.app.run_flight`) with
configs/mock_case2.toml, then the link-budget summary.

The mock's target reports the paper's reference (40) as FOLLOW_TARGET at 20 Hz with 5 mm noise
(the issue's reference conditions); ``--truth`` of the mock goes into the log directory beside
the tlog, for replay's figures.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from companion.app import RunRequest, run_flight
from companion.config import Config, load_config
from companion.config_files import config_path
from companion.flight import FlightOptions

DEMO_CONFIG = config_path("mock_case2")  # shipped: found in a checkout or installed
TARGET_RATE_HZ = 20.0
TARGET_NOISE_M = 0.005
# the mock's target message -> companion run's --reference, and its frame on the wire (B):
# MAVLink 2 header + CRC (12 B) + payload (FOLLOW_TARGET 93 B, LOCAL_POSITION_NED 28 B)
TARGET_REFERENCE = {"follow_target": "follow-target", "local_position_ned": "local-position"}
TARGET_FRAME_B = {"follow_target": 105, "local_position_ned": 40}
DEMO_TRANSPORTS = {"udp": (), "serial": ("--serial", "pty"), "tcp": ("--tcp", "0")}  # sitl-mock flags


def run_demo(duration_s: float, speed: float, log_dir: Path, verbose: bool,
             seed: int = 1, cfg: Config | None = None, target_rate_hz: float = TARGET_RATE_HZ,
             stem: str | None = None, mock_config: Path | None = None,
             link: str | None = None, transport: str = "udp",
             target_message: str = "follow_target") -> tuple[dict[str, Any], bool]:
    """Start the mock, fly, stop the mock; returns (summary, ok).

    ``cfg`` (default configs/mock_case2.toml), the target's report rate and the log stem are
    parameters so that benchmarks/compare.py flies exactly this flight with other settings;
    ``mock_config`` is the mock's own configuration (``sitl-mock --config``; default its
    built-in vehicle, e.g. configs/mock_px4sih.toml for the PX4 SIH-like one).  ``link``: a
    profile of configs/links (or a .toml path); the flight then goes through a ``companion
    link-emulator`` child between the mock and the companion (:func:`_start_link`), seeded with
    ``seed``, and the summary gains its counts under ``link_emulator``.  ``transport``: the
    onboard link, ``udp`` (as PX4 SITL), ``serial`` (a pseudo-terminal pair, as a TELEM2 cable)
    or ``tcp`` (the mock serves TCP); the emulator relays UDP only.
    """
    from sitl_mock.launch import start_mock

    if not speed > 0:
        raise ValueError(f"--speed must be > 0, got {speed}")
    cfg = load_config(DEMO_CONFIG) if cfg is None else cfg
    stem = stem or "demo-" + time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    log_dir.mkdir(parents=True, exist_ok=True)
    truth = log_dir / f"{stem}.truth.jsonl"
    if transport not in DEMO_TRANSPORTS:
        raise ValueError(f"--transport must be one of {', '.join(DEMO_TRANSPORTS)}, "
                         f"got {transport!r}")
    if link is not None and transport != "udp":
        raise ValueError("--link (the radio emulator) relays UDP: use it with --transport udp")
    mock_args = ("--config", str(mock_config)) if mock_config is not None else ()
    link_ports = _link_ports() if link is not None else None
    if link_ports is not None:  # the mock sends to the emulator, not to the companion
        mock_args += ("--onboard-remote", f"127.0.0.1:{link_ports[0]}")
        mock_args += mock_data_rate_args(link)
    mock_args += DEMO_TRANSPORTS[transport]
    mock = start_mock("--speed", f"{speed:g}", "--seed", str(seed), "--truth", str(truth),
                      "--target-rate", f"{target_rate_hz:g}", "--target-noise", f"{TARGET_NOISE_M:g}",
                      "--target-message", target_message,
                      *mock_args, own_session=True)  # a Ctrl-C lands: the mock must outlive it
    emulator = None
    try:
        companion_port = mock.onboard_remote
        if link is not None and link_ports is not None:
            emulator = _start_link(link, mock.onboard_port, link_ports, seed)
            companion_port = link_ports[1]
        url = {"udp": lambda: f"udpin://127.0.0.1:{companion_port}",
               "serial": lambda: f"serial://{mock.ready['onboard_serial']}:921600",
               "tcp": lambda: "tcp://{}:{}".format(*mock.ready["onboard_tcp"])}[transport]()
        req = RunRequest(url, cfg,
                         FlightOptions(duration_s=duration_s, settle_s=cfg.simulation.settle_s,
                                       reference=TARGET_REFERENCE[target_message]),
                         log_dir, verbose=verbose, log_stem=stem)
        summary, ok = run_flight(req)
    finally:
        link_report = emulator.stop() if emulator is not None else None
        _, err = mock.stop()
    if link is not None:
        summary["link_emulator"] = link_report
    try:
        summary["mock_counters"] = mock.counters(err)
    except AssertionError:
        summary["mock_counters"] = None
    summary["truth"] = str(truth)
    if summary.get("sidecar"):
        summary.update(truth_metrics(Path(summary["sidecar"]), truth, cfg.simulation.settle_s,
                                     cfg.flight.reference_offset_ned_m))
    summary["speed"] = speed
    summary["target_message"] = target_message
    summary["link_budget"] = link_budget_hook(summary.get("tlog"))
    return summary, ok


def mock_data_rate_args(link: str) -> tuple[str, ...]:
    """sitl-mock's ``--data-rate`` for the profile's ``[link] autopilot_data_rate_bytes_s``
    (PX4 slows its streams to its port's MAV_X_RATE: so does the mock), or () for none."""
    from companion.linkemu.profile import load_profile

    try:
        rate = load_profile(link).link.autopilot_data_rate_bytes_s
    except ValueError:  # a bad profile: the emulator's own start says so, in one line
        return ()
    return ("--data-rate", f"{rate:g}") if rate > 0 else ()


def _link_ports() -> tuple[int, int]:
    """(where the mock sends: the emulator's autopilot side, where the companion listens)."""
    from sitl_mock.launch import free_udp_ports

    a, b = free_udp_ports(2)
    return a, b


def _start_link(link: str, autopilot_port: int, ports: tuple[int, int], seed: int) -> Any:
    """The ``companion link-emulator`` child between the mock and the companion."""
    from companion.app import RunError
    from companion.linkemu.launch import EmulatorStartError, start_emulator

    try:
        return start_emulator(link, autopilot_port, ports[0], ports[1], seed=seed)
    except EmulatorStartError as exc:
        raise RunError(str(exc)) from None


def link_budget_hook(tlog: str | None) -> Any:
    """The link-budget report of the tlog (issue 6), from companion/flightlog/linkbudget.py if present.

    HOOK: ``companion.flightlog.linkbudget.report(tlog_path) -> dict`` (JSON-ready), printed by
    ``companion.flightlog.linkbudget_cli.print_report(rep)``.  Without the module (or on its error) the demo
    still works: None (or ``{"error": ...}``) here, and the CLI prints the setpoint count, bytes
    and rate it measured itself.
    """
    if tlog is None:
        return None
    try:
        from companion.flightlog import linkbudget
    except ImportError:
        return None
    fn = getattr(linkbudget, "report", None)
    if not callable(fn):
        return None
    try:
        return fn(tlog)
    except Exception as exc:  # noqa: BLE001 - the summary must never fail a landed flight
        return {"error": f"{type(exc).__name__}: {exc}"}


def print_link_budget(summary: dict[str, Any]) -> None:
    """The colleague's tables when the hook produced a report, else our own one line."""
    rep = summary.get("link_budget")
    if isinstance(rep, dict) and "setpoints" in rep:
        try:
            from companion.flightlog.linkbudget_cli import print_report

            print_report(rep)
            return
        except Exception:  # noqa: BLE001, S110 - fall back to our own line below
            pass
    rate = summary.get("setpoints_per_s")
    rate_text = f"{rate:.2f} setpoints/s while tracking" if rate is not None else "no tracking"
    print(f"link budget: {summary.get('setpoints_sent')} setpoints "
          f"({summary.get('setpoint_bytes')} B of {summary.get('bytes_sent')} B sent), {rate_text}")


def truth_metrics(sidecar: Path, truth: Path, settle_s: float,
                  offset_ned_m: tuple[float, float, float]) -> dict[str, Any]:
    """Tracking error against the mock's ground truth: the true vehicle against the true,
    noise-free target (+ offset), over the same window as ``rmse_ep_m`` (tracking, after
    ``settle_s``).  ``rmse_ep_m`` is against the reference the companion used (conditioned
    reports); this is what the user actually got, and what ``companion simulate`` reports.
    ``rmse_true_ref_m`` / ``rmse_true_follow_m`` split it: the reference against the true
    target, the true vehicle against the reference (companion.flightlog.reference_split)."""
    from companion.flightlog.reference_split import truth_metrics as from_logs

    return from_logs(sidecar, truth, settle_s, offset_ned_m)
