"""The demo's whole flight through an emulated radio, in one process and in virtual time.

Why: ``companion demo --link NAME`` runs three processes on the wall clock (mock, link emulator,
companion); a flight takes its real duration, and what the host's scheduler does to the timing
changes the result from run to run.  Every part of that chain is sans-I/O underneath: the mock
autopilot and its target (sitl_mock.autopilot / sitl_mock.target), the radio
(companion.linkemu.channel, with its RADIO_STATUS), the MAVLink session and the flight core.
Here the same objects, built as the demo builds them, exchange the same bytes, but on one
virtual clock stepped ``step_s`` at a time: the flight is reproducible bit for bit from its
seed, and runs as fast as the host computes it.  The companion's side is the very
:class:`companion.flightloop.FlightLoop` of ``companion run`` (its :meth:`process`, with the
virtual clock), so the predictor, the trigger, the downlink plan and the TIMESYNC clock under
study are the flown ones.

What it leaves out: UDP sockets and the OS (none of the host's delays), and the companion's own
computing time (a step takes no virtual time).  The demo over real processes stays the judge.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.app import _summary, downlink_plan, link_figures, session_config
from companion.config import Config
from companion.demo import (
    TARGET_NOISE_M,
    TARGET_RATE_HZ,
    TARGET_REFERENCE,
    mock_data_rate_args,
    truth_metrics,
)
from companion.demo_cli import demo_flight_for_link
from companion.flight import FlightCore, FlightOptions
from companion.flightlog.recorder import open_recorder_in
from companion.flightloop import FlightLoop
from companion.link.session import OffboardSession
from companion.linkemu.channel import DOWNLINK, UPLINK, LinkChannel, seeded_rngs
from companion.linkemu.edge import RadioChannel, channel_report
from companion.linkemu.profile import load_profile
from sitl_mock.__main__ import apply_flags, build_parser
from sitl_mock.autopilot import ONBOARD, Autopilot
from sitl_mock.config import default_config
from sitl_mock.config import load_config as load_mock_config
from sitl_mock.target import TargetSystem
from sitl_mock.truth import TruthWriter

EPOCH_S = 1_000.0  # the companion's virtual monotonic clock at the mock's boot, s


@dataclass
class _RadioEnd:
    """The companion's end of the emulated radio: what it sends goes on the uplink now."""

    radio: RadioChannel
    clock: Any
    url: str = "virtual://radio"

    def send(self, data: bytes) -> bool:
        self.radio.push(UPLINK, data, self.clock())
        return True

    def set_peer(self, addr: Any) -> None:  # one peer: the autopilot's radio
        pass


def fly_linked(link: str, *, cfg: Config | None = None, duration_s: float = 20.0, seed: int = 1,
               log_dir: Path, stem: str = "linked", mock_config: Path | None = None,
               target_message: str = "auto", step_s: float = 0.001,
               max_virtual_s: float | None = None,
               trace: list[tuple[int, float, float, bytes]] | None = None,
               target_noise_m: float = TARGET_NOISE_M, disturbance: bool | None = None,
               ) -> tuple[dict[str, Any], bool]:
    """Fly ``companion demo --link LINK`` (same configs, same seed) in virtual time.

    Returns (summary, ok) with the demo's keys that do not depend on processes:
    ``rmse_true_ep_m``, ``landed``, ``offboard_failsafes``, ``link_share``, the byte rates,
    ``link_delay_ms``, ``rtt_ms`` ... and ``link_emulator`` (the channel's counts).
    ``trace``, when given, receives (direction, sent s, delivered s, datagram) of every
    datagram the radio delivered (mock time).  ``target_noise_m`` (the target's report noise,
    std per axis) and ``disturbance`` (the mock's (41) on / off; None: as its config says) are
    the demo's unless given: the error budget (benchmarks/link_error_budget.py) turns them off.
    """
    cfg, target_message = demo_flight_for_link(link, cfg, target_message)
    assert cfg is not None
    profile = load_profile(link)
    mock_args = ["--seed", str(seed), "--target-rate", f"{TARGET_RATE_HZ:g}",
                 "--target-noise", f"{target_noise_m:g}", "--target-message", target_message,
                 *mock_data_rate_args(link)]
    if disturbance is not None:
        mock_args.append("--disturbance" if disturbance else "--no-disturbance")
    base = load_mock_config(mock_config) if mock_config is not None else default_config()
    mcfg = apply_flags(base, build_parser().parse_args(mock_args))
    ap = Autopilot(mcfg)
    target = TargetSystem(mcfg.target, mcfg.home, np.random.default_rng(mcfg.target.seed))
    radio = RadioChannel(LinkChannel(profile, seeded_rngs(seed)))
    sent_at: dict[int, float] = {}
    if trace is not None:  # each datagram's own send time, by identity
        push = radio.push

        def traced_push(direction: int, data: bytes, t_s: float) -> None:
            sent_at[id(data)] = t_s
            push(direction, data, t_s)

        radio.push = traced_push  # type: ignore[method-assign]

    t = [0.0]

    def clock() -> float:
        return EPOCH_S + t[0]

    log_dir.mkdir(parents=True, exist_ok=True)
    recorder = open_recorder_in(log_dir, stem, clock=clock)
    opts = FlightOptions(duration_s=duration_s, settle_s=cfg.simulation.settle_s,
                         reference=TARGET_REFERENCE[target_message])
    core = FlightCore(cfg, opts)
    plan = downlink_plan(cfg)
    session = OffboardSession(session_config(cfg, plan))
    end = _RadioEnd(radio, lambda: t[0])  # the channel runs on the mock's time
    loop = FlightLoop(end, session, core, recorder, threading.Event(),  # type: ignore[arg-type]
                      connect_timeout_s=cfg.flight.connect_timeout_s, clock=clock)
    truth_path = log_dir / f"{stem}.truth.jsonl"
    fl = cfg.flight
    limit = max_virtual_s if max_virtual_s is not None else (
        fl.connect_timeout_s + 30.0 + duration_s + fl.target_timeout_s
        + opts.approach_timeout_s + fl.land_timeout_s)
    with truth_path.open("w", encoding="utf-8") as fh:
        truth = TruthWriter(fh, mcfg, mcfg.target.enabled)
        loop.begin()
        next_tick = 0.0
        try:
            while core.phase != "done" and t[0] < limit:
                t[0] += step_s
                now = t[0]
                ap.advance(now)
                for lk, data in ap.data_to_send():
                    if lk == ONBOARD:
                        radio.push(DOWNLINK, data, now)
                for data in target.advance(ap.t_s):
                    radio.push(DOWNLINK, data, now)
                truth.write_states(ap.truth_to_write())
                down = []
                for direction, data in radio.pop_due(now):
                    if trace is not None:
                        trace.append((direction, sent_at.pop(id(data), now), now, data))
                    if direction == UPLINK:
                        ap.receive(ONBOARD, data)
                    else:
                        down.append(data)
                for data in down:  # one wake-up per datagram, as the asyncio loop reads them
                    loop.process([data])
                if now >= next_tick:  # the loop's timer wake-ups between datagrams
                    loop.process([])
                    next_tick = now + loop.tick_s
        finally:
            loop.end()
            recorder.close()
            truth.close(ap.t_s, ap.counters())
    summary = _summary(core, loop.stats, session, recorder.tlog_path, recorder.sidecar_path)
    summary.update(link_figures(loop.stats, cfg.link.capacity_bytes_s))
    summary["downlink_plan"] = plan.as_dict() if plan is not None else None
    summary["virtual_s"] = t[0]
    summary["link_emulator"] = channel_report(radio, profile, seed, t[0])
    summary["truth"] = str(truth_path)
    if summary.get("sidecar"):
        summary.update(truth_metrics(Path(summary["sidecar"]), truth_path,
                                     cfg.simulation.settle_s, cfg.flight.reference_offset_ned_m))
    ok = core.finished is not None and core.finished.ok
    return summary, ok
