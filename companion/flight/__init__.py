"""Sans-I/O flight logic of ``companion run``: phases, reference, controller, transmissions.

``FlightCore`` (core.py) is fed the session's events and returns actions; ``inputs.py`` makes its
inputs and setpoints plain records so replay can re-run a flight through the same lines
(:func:`rerun`).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from companion.config import Config, config_from_dict
from companion.flight.core import FlightCore, FlightOptions
from companion.flight.inputs import (
    ClockTick,
    CommandAction,
    FinishedAction,
    NoteAction,
    SetpointAction,
    StepAction,
    StopRequest,
    decode_input,
    encode_input,
    is_flight_input,
)

__all__ = [
    "ClockTick", "CommandAction", "FinishedAction", "FlightCore", "FlightOptions", "NoteAction",
    "SetpointAction", "StepAction", "StopRequest", "decode_input", "encode_input",
    "is_flight_input", "load_recorded_flight", "rerun", "rerun_recorded", "start_record",
]

CONFIG_SECTIONS = ("vehicle", "observer", "gains", "fuzzy", "trigger", "limits", "reference",
                   "conditioning", "simulation", "plant", "flight", "predictor",
                   "safety", "link")


def start_record(cfg: Config, options: FlightOptions) -> dict[str, Any]:
    """Fields of the sidecar's ``flight_start`` record: everything a re-run needs besides inputs."""
    return {
        "config_source": cfg.source,
        "config": {name: dataclasses.asdict(getattr(cfg, name)) for name in CONFIG_SECTIONS},
        "options": dataclasses.asdict(options),
    }


def load_recorded_flight(sidecar: str | Path) -> tuple[Config, FlightOptions, list[dict[str, Any]],
                                                      list[dict[str, Any]]]:
    """(config, options, flight_input records, flight_setpoint records) of a recorded flight.

    Lines that do not parse (a kill -9 can cut the last one) are skipped.
    """
    start: dict[str, Any] | None = None
    inputs: list[dict[str, Any]] = []
    setpoints: list[dict[str, Any]] = []
    for line in Path(sidecar).read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        kind = rec.get("kind")
        if kind == "flight_start" and start is None:
            start = rec
        elif kind == "flight_input":
            inputs.append(rec)
        elif kind == "flight_setpoint":
            setpoints.append(rec)
    if start is None:
        raise ValueError(f"{sidecar}: no flight_start record (not a companion run sidecar?)")
    cfg = config_from_dict(start["config"], source=str(start.get("config_source", sidecar)))
    opt = FlightOptions(**start["options"])
    return cfg, opt, inputs, setpoints


def rerun(cfg: Config, options: FlightOptions,
          input_records: Iterable[Mapping[str, Any]]) -> list[tuple[int, SetpointAction]]:
    """Feed recorded ``flight_input`` records (in order) through a fresh core.

    Returns ``(seq, setpoint)`` for every setpoint decided, ``seq`` being the input's index, to
    compare with the recorded ``flight_setpoint`` records.
    """
    core = FlightCore(cfg, options)
    out: list[tuple[int, SetpointAction]] = []
    for seq, rec in enumerate(input_records):
        for action in core.feed(decode_input(rec)):
            if isinstance(action, SetpointAction):
                out.append((seq, action))
    return out


def rerun_recorded(sidecar: str | Path) -> list[SetpointAction]:
    """The setpoints a fresh core decides on a recorded flight's inputs, with its own config.

    For ``companion replay --verify``: compare with the sidecar's ``flight_setpoint`` records
    (exact doubles) and the tlog's SET_ATTITUDE_TARGET frames (float32).
    """
    cfg, options, inputs, _ = load_recorded_flight(sidecar)
    return [a for _, a in rerun(cfg, options, inputs)]
