"""The edge of ``companion identify --target``: fly the identification flight over a link
(UDP, TCP or serial: companion/io/url.py).

The same wiring as ``companion run`` (companion/app.py): one link, the offboard session,
the flight recorder (.tlog + .jsonl), and :func:`companion.app.fly` shuttling datagrams; only
the flight core is :class:`~companion.identify.mission.IdentifyCore`.  Ctrl-C / SIGTERM land.
"""

from __future__ import annotations

import asyncio
import sys
import time
from pathlib import Path
from typing import Any

from companion.app import (
    NoAutopilotError,
    RunError,
    fly,
    release_signals,
    session_config,
    stop_on_signals,
)
from companion.config import Config
from companion.flightlog.recorder import open_recorder_in
from companion.identify.hover import HoverGains
from companion.identify.mission import (
    ExcitationPlan,
    IdentifyCore,
    identification_config,
    identification_options,
)
from companion.io.links import LinkOpenError, open_link, parse_link_url
from companion.link.session import OffboardSession


def fly_identification(url: str, cfg: Config, plan: ExcitationPlan, log_dir: Path,
                       verbose: bool = True, hover: HoverGains | None = HoverGains(),
                       ) -> tuple[dict[str, Any], bool]:
    """Fly it; returns (the flight's summary with ``tlog``, ok).  RunError on no autopilot.
    ``hover`` None: the paper's controller of ``cfg`` holds the hover."""
    return asyncio.run(_fly(url, cfg, plan, log_dir, verbose, hover))


async def _fly(url: str, cfg: Config, plan: ExcitationPlan, log_dir: Path, verbose: bool,
               hover: HoverGains | None) -> tuple[dict[str, Any], bool]:
    target = parse_link_url(url, "autopilot", "--target")  # ValueError: one line
    cfg = identification_config(cfg)
    options = identification_options(plan)
    try:
        link = await open_link(target)
    except LinkOpenError as exc:
        raise RunError(str(exc)) from None
    try:
        stem = "identify-" + time.strftime("%Y%m%d-%H%M%S", time.gmtime())
        if (log_dir / f"{stem}.tlog").exists():  # two identifications within a second
            stem += f"-{time.monotonic_ns() % 1_000_000:06d}"
        try:
            recorder = open_recorder_in(log_dir, stem)
        except OSError as exc:
            raise RunError(f"cannot write the flight log in {log_dir}: {exc}") from None
        core = IdentifyCore(cfg, options, plan, hover)
        session = OffboardSession(session_config(cfg))
        loop = asyncio.get_running_loop()
        stop = stop_on_signals(loop)

        def say(text: str) -> None:
            if verbose:
                print(f"companion identify: {text}", file=sys.stderr, flush=True)

        fl = cfg.flight
        hard = fl.connect_timeout_s + 10.0 + 10 * (options.approach_timeout_s + fl.land_timeout_s)
        try:
            stats = await fly(link, session, core, recorder, stop,
                              connect_timeout_s=fl.connect_timeout_s, say=say,
                              hard_timeout_s=hard)
        except NoAutopilotError as exc:
            recorder.discard_if_nothing_heard()  # no empty log after a failed connect
            raise RunError(str(exc)) from None
        finally:
            recorder.close()
            release_signals(loop)
    finally:
        link.close()
    summary = core.summary()
    summary.update({
        "setpoints_transmitted": stats.setpoints_transmitted,
        "setpoints_refused": stats.setpoints_refused,
        "frames_received": stats.frames_received,
        "warnings": stats.warnings[-10:],
        "tlog": str(recorder.tlog_path) if recorder.tlog_path else None,
        "sidecar": str(recorder.sidecar_path) if recorder.sidecar_path else None,
    })
    ok = core.finished is not None and core.finished.ok and core.excitations_done
    return summary, ok
