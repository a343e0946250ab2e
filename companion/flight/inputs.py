"""The flight core's inputs and outputs as plain records, so a flight can be re-run offline.

Why: replay --verify must feed the recorded inputs through the *same* ``FlightCore`` and get the
same setpoints to 1e-9.  Every input the core sees is a frozen event of ``companion.link.events``
(or a :class:`StopRequest`); :func:`encode_input` turns it into a JSON-safe dict (floats keep
their exact value: JSON writes ``repr(float)``), :func:`decode_input` rebuilds it *without*
re-running the constructors' normalisation (that could move a quaternion by one ulp).

Sidecar layout (JSON lines written by ``companion.flightlog.recorder``; see companion/app.py):

* ``{"k":"event","kind":"flight_start","config":{section: {key: value}},"options":{...}}``:
  the whole configuration and the FlightOptions (``companion.flight.load_recorded_flight``).
* ``{"k":"event","kind":"flight_input","seq":N,"type":"LocalPosition","data":{...}}``: one per
  input, in the order fed; ``seq`` counts from 0.
* ``{"k":"event","kind":"flight_setpoint","seq":N,"t_s":..,"omega_frd_rad_s":[..],
  "thrust_norm":..,"cause":..}``: every setpoint the core decided, ``seq`` = the input that
  caused it.
* ``{"k":"step","t_s":..,"signals":{...}}``: the controller's signals per control step.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

from companion.link import events as ev


@dataclass(frozen=True, slots=True)
class ClockTick:
    """The driver's estimate of the autopilot's time now, s: the newest state sample's
    time_boot_ms plus the time since it arrived (at the autopilot clock's rate).  Between
    samples it lets the core step the controller on the predictor's bridge ([predictor]
    bridge_hz); recorded like every input, so a re-run sees the same instants.

    ``step`` False: only the time, no control step (the driver tells the time before the
    state samples of a datagram, so their step acts for now, not for the last tick)."""

    t_s: float
    step: bool = True


@dataclass(frozen=True, slots=True)
class StopRequest:
    """Ctrl-C / SIGTERM / end of the run asked by the driver: land now."""

    reason: str


FlightInput = (
    ev.AutopilotConnected | ev.AutopilotLost | ev.LocalPosition | ev.AttitudeQuaternion
    | ev.TargetReport | ev.CommandAck | ev.CommandTimeout | ev.ModeChanged | ev.ArmedChanged
    | ev.LandedState | ev.AutopilotRebooted | ev.AutopilotVersion | ev.AttitudeTargetEcho
    | ev.LinkTiming | StopRequest | ClockTick
)

INPUT_TYPES: Mapping[str, type] = {
    cls.__name__: cls
    for cls in (
        ev.AutopilotConnected, ev.AutopilotLost, ev.LocalPosition, ev.AttitudeQuaternion,
        ev.TargetReport, ev.CommandAck, ev.CommandTimeout, ev.ModeChanged, ev.ArmedChanged,
        ev.LandedState, ev.AutopilotRebooted, ev.AutopilotVersion, ev.AttitudeTargetEcho,
        ev.LinkTiming, StopRequest, ClockTick,
    )
}


def is_flight_input(obj: object) -> bool:
    """True for the event types the flight core consumes (others are logged, not fed)."""
    return type(obj).__name__ in INPUT_TYPES and isinstance(obj, tuple(INPUT_TYPES.values()))


def encode_input(obj: Any) -> dict[str, Any]:
    """``{"type": name, "data": {field: value}}`` with tuples as lists."""
    data = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        data[f.name] = list(value) if isinstance(value, tuple) else value
    return {"type": type(obj).__name__, "data": data}


def decode_input(record: Mapping[str, Any]) -> Any:
    """Inverse of :func:`encode_input` (raises KeyError/TypeError on a malformed record).

    A field with a default may be missing (a log written before the field existed)."""
    cls = INPUT_TYPES[record["type"]]
    data = record["data"]
    obj: Any = object.__new__(cls)
    for f in dataclasses.fields(cls):
        if f.name not in data and f.default is not dataclasses.MISSING:
            value = f.default
        else:
            value = data[f.name]
        object.__setattr__(obj, f.name, tuple(value) if isinstance(value, list) else value)
    return obj


class SetpointAction(NamedTuple):
    """Transmit SET_ATTITUDE_TARGET (type_mask 128) now."""

    t_s: float  # autopilot time of the control step, s
    omega_frd_rad_s: tuple[float, float, float]
    thrust_norm: float  # thrust_n / vehicle.thrust_max_n, in [0, 1]
    cause: str  # initial, trigger, thrust, keepalive, resend, entry, spoolup, safety


class CommandAction(NamedTuple):
    """A command for the session: "offboard" (DO_SET_MODE 1, 6), "arm", "land" (1, 4, 6),
    "hold" (1, 4, 3: AUTO.LOITER, after a safety trip), "version" (REQUEST_MESSAGE
    AUTOPILOT_VERSION: is it the mock?)."""

    name: str


class StepAction(NamedTuple):
    """One control step's signals, for the recorder's sidecar."""

    t_s: float
    signals: dict[str, Any]


class NoteAction(NamedTuple):
    """Something the user should read (phase changes, rejections, warnings)."""

    kind: str
    text: str


class FinishedAction(NamedTuple):
    """The flight is over: ``ok`` when it landed and disarmed as planned."""

    ok: bool
    reason: str


Action = SetpointAction | CommandAction | StepAction | NoteAction | FinishedAction


def setpoints_of(actions: Iterable[Any]) -> list[SetpointAction]:
    return [a for a in actions if isinstance(a, SetpointAction)]
