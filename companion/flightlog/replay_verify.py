"""``companion replay --verify``: do the recorded transmissions follow from the recorded inputs?

Why: a flight should be debuggable offline, bit for bit. The recorder's sidecar holds what the
flight core was fed (``flight_input`` events) and what it decided (``flight_setpoint``
events); the tlog holds what went on the wire. :func:`verify` re-runs the inputs through a
pluggable ``rerun(inputs) -> [setpoint, ...]`` and reports, per setpoint, where (index and
autopilot time) and by how much the instants or values differ:

* recomputed vs decided: instants ``t_s`` and values to 1e-9, causes equal;
* wire vs decided: values as float32 (what SET_ATTITUDE_TARGET carries), so an edited tlog
  fails too. Without decided records the recomputed setpoints are compared with the wire.

The real rerun (``companion.flight.rerun`` with the flight's config and options) is wired by
:func:`default_rerun` re-runs ``companion.flight`` with the config and options the flight
recorded in its sidecar.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.flightlog.linkbudget import directions, setpoint_indices
from companion.flightlog.sidecar import Sidecar, read_sidecar, sidecar_path_for
from companion.flightlog.tlog import TlogScan, decode_set_attitude_target, resolve_tlog, scan_tlog


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One setpoint: its instant ``t_s`` (autopilot time, s) and its values.

    Field-compatible with ``companion.flight.SetpointAction``, so a rerun may return those.
    """

    t_s: float
    omega_frd_rad_s: tuple[float, float, float]
    thrust_norm: float
    cause: str | None = None


@dataclass(frozen=True, slots=True)
class FlightInputs:
    """What a rerun gets from a recorded flight.

    ``inputs``: the sidecar's ``flight_input`` events in order (what the flight core was fed);
    ``decided``: its ``flight_setpoint`` events (what the core decided, exact doubles);
    ``wire``: the SET_ATTITUDE_TARGET frames of the tlog (float32 values, ``t_s`` =
    time_boot_ms / 1000 on the session's clock, informative only).
    """

    tlog_path: Path
    sidecar_path: Path | None
    inputs: tuple[dict[str, Any], ...]
    decided: tuple[Setpoint, ...]
    wire: tuple[Setpoint, ...]
    steps: tuple[dict[str, Any], ...]
    others: tuple[dict[str, Any], ...]
    sidecar_short: str | None = None  # why the sidecar does not cover the whole tlog, if so


@dataclass(frozen=True, slots=True)
class Mismatch:
    """Where two setpoint sequences differ, and by how much."""

    stage: str  # "rerun": recomputed vs decided; "wire": tlog frames vs decided
    index: int  # setpoint number in the flight, from 0
    field: str  # t_s, omega_x/y/z, thrust_norm, cause, missing, extra
    recorded: float | str | None
    recomputed: float | str | None
    delta: float | None
    t_s: float | None = None  # instant of the recorded setpoint (of the recomputed if extra)


@dataclass(frozen=True, slots=True)
class VerifyResult:
    ok: bool
    n_recorded: int
    n_recomputed: int
    n_mismatches: int
    max_abs_delta: float
    mismatches: tuple[Mismatch, ...] = field(default=())  # the first ones, for the report
    notes: tuple[str, ...] = ()  # why it cannot be OK beyond the mismatches (truncated sidecar)

    def describe(self) -> str:
        """One line when OK; else a headline, the notes and one line per reported mismatch."""
        if self.ok:
            return (f"verify: OK, {self.n_recorded} setpoints reproduced "
                    f"(max |delta| {self.max_abs_delta:.3g})")
        head = (f"verify: MISMATCH, {self.n_mismatches} difference(s); recorded {self.n_recorded} "
                f"setpoints, recomputed {self.n_recomputed}")
        rows = [f"  [{m.stage}] setpoint {m.index}"
                + (f" at t={m.t_s:.3f} s" if m.t_s is not None else "")
                + f": {m.field} recorded {m.recorded!r} "
                f"recomputed {m.recomputed!r}" + (f" (delta {m.delta:.3g})" if m.delta is not None else "")
                for m in self.mismatches]
        return "\n".join([head, *(f"  {n}" for n in self.notes), *rows])


Rerun = Callable[[FlightInputs], Sequence[Any]]  # -> Setpoint-like objects, in order


def _f32(x: float) -> float:
    """The value as a float32 on the wire."""
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def compare_setpoints(recorded: Sequence[Any], recomputed: Sequence[Any], *, tol: float = 1e-9,
                      stage: str = "rerun", compare_time: bool = True, as_float32: bool = False,
                      max_report: int = 20) -> VerifyResult:
    """Pairwise, in order: same instants and values to ``tol``, same cause when both have one.

    ``as_float32`` rounds both sides to float32 first (a wire frame against a decision);
    ``compare_time=False`` skips instants (the wire's time_boot_ms is the session's clock).
    """
    found: list[Mismatch] = []
    max_delta = 0.0
    conv = _f32 if as_float32 else float
    for i, (a, b) in enumerate(zip(recorded, recomputed)):
        pairs = [("t_s", a.t_s, b.t_s)] if compare_time else []
        pairs += [(f"omega_{ax}", a.omega_frd_rad_s[k], b.omega_frd_rad_s[k]) for k, ax in enumerate("xyz")]
        pairs.append(("thrust_norm", a.thrust_norm, b.thrust_norm))
        for name, va, vb in pairs:
            delta = conv(vb) - conv(va)
            max_delta = max(max_delta, abs(delta)) if math.isfinite(delta) else math.inf
            if not abs(delta) <= tol:
                found.append(Mismatch(stage, i, name, va, vb, delta, a.t_s))
        ca, cb = getattr(a, "cause", None), getattr(b, "cause", None)
        if ca is not None and cb is not None and ca != cb:
            found.append(Mismatch(stage, i, "cause", ca, cb, None, a.t_s))
    n = min(len(recorded), len(recomputed))
    found += [Mismatch(stage, i, "missing", recorded[i].t_s, None, None, recorded[i].t_s)
              for i in range(n, len(recorded))]
    found += [Mismatch(stage, i, "extra", None, recomputed[i].t_s, None, recomputed[i].t_s)
              for i in range(n, len(recomputed))]
    return VerifyResult(not found, len(recorded), len(recomputed), len(found), max_delta,
                        tuple(found[:max_report]))


def wire_setpoints(scan: TlogScan, side: Sidecar | None) -> list[Setpoint]:
    """The companion's SET_ATTITUDE_TARGET frames of a tlog, in order, with their causes."""
    out = []
    for i in setpoint_indices(scan, side):
        f = decode_set_attitude_target(scan.frame(int(i)))
        cause = side.tx.get(int(i), (None, -1))[0] if side is not None else None
        out.append(Setpoint(int(f["time_boot_ms"]) / 1e3, tuple(f["omega_frd_rad_s"]),  # type: ignore[arg-type, call-overload]
                            float(f["thrust_norm"]), cause))  # type: ignore[arg-type]
    return out


def _decided(rec: dict[str, Any]) -> Setpoint | None:
    try:
        w = tuple(float(x) for x in rec["omega_frd_rad_s"])
        return Setpoint(float(rec["t_s"]), (w[0], w[1], w[2]), float(rec["thrust_norm"]), rec.get("cause"))
    except (KeyError, TypeError, ValueError, IndexError):
        return None


def load_inputs(flight: str | Path) -> FlightInputs:
    """Everything a rerun may need from a recorded flight (a tlog or its directory)."""
    tlog = resolve_tlog(flight)
    side_p = sidecar_path_for(tlog)
    side = read_sidecar(side_p) if side_p is not None else None
    others = side.others if side is not None else ()
    def kind(r: dict[str, Any]) -> Any:
        return r.get("kind") if r.get("k") == "event" else r.get("k")

    inputs = tuple(r for r in others if kind(r) in ("flight_input", "input"))
    decided = tuple(s for r in others if kind(r) == "flight_setpoint" and (s := _decided(r)) is not None)
    scan = scan_tlog(tlog)
    short = next((w for w in directions(scan, side)[2] if "ends before the tlog" in w), None) \
        if side is not None else None
    return FlightInputs(tlog, side_p, inputs, decided,
                        tuple(wire_setpoints(scan, side)),
                        side.steps if side is not None else (),
                        tuple(r for r in others if kind(r) not in ("flight_input", "input", "flight_setpoint")),
                        short)


def default_rerun(inputs: FlightInputs) -> Sequence[Any]:
    """Re-run the recorded inputs through a fresh flight core, with the flight's own config and
    options (recorded in the sidecar's ``flight_start`` event): the same code as in flight."""
    from companion.flight import load_recorded_flight, rerun

    if inputs.sidecar_path is None:
        raise NotImplementedError("replay --verify needs the flight's sidecar (.jsonl) beside the tlog")
    cfg, options, records, _ = load_recorded_flight(inputs.sidecar_path)
    return [a for _seq, a in rerun(cfg, options, records)]


def verify(flight: str | Path, rerun: Rerun | None = None, *, tol: float = 1e-9) -> VerifyResult:
    """Re-run the recorded inputs; compare with the recorded transmissions.

    Two checks, merged: (1) ``rerun(inputs)`` against the sidecar's decided setpoints
    (instants and values to ``tol``; against the tlog's frames, as float32 and without
    instants, when the sidecar has none); (2) the tlog's frames against the decided setpoints
    (float32, as sent), so an altered tlog or an altered sidecar both fail; and a sidecar
    that ends before its tlog (frames from the companion it does not tag) never passes, since
    the setpoints past its end were checked against nothing.
    """
    inputs = load_inputs(flight)
    recomputed = list((rerun or default_rerun)(inputs))
    if inputs.decided:
        res = compare_setpoints(inputs.decided, recomputed, tol=tol)
        wire = compare_setpoints(inputs.decided, inputs.wire, tol=tol, stage="wire",
                                 compare_time=False, as_float32=True)
    else:
        res = compare_setpoints(inputs.wire, recomputed, tol=tol, compare_time=False, as_float32=True)
        wire = VerifyResult(True, 0, 0, 0, 0.0)
    found = res.mismatches + wire.mismatches
    notes = (inputs.sidecar_short,) if inputs.sidecar_short else ()
    return VerifyResult(res.ok and wire.ok and not notes, res.n_recorded, res.n_recomputed,
                        res.n_mismatches + wire.n_mismatches, max(res.max_abs_delta, wire.max_abs_delta),
                        found[:20], notes)
