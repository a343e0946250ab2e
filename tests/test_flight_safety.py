"""The supervisor inside the flight core (sans-I/O): a trip stops the setpoints and hands over."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion.config import load_config
from companion.flight import (
    CommandAction,
    FinishedAction,
    FlightCore,
    FlightOptions,
    NoteAction,
    SetpointAction,
    StopRequest,
    encode_input,
    rerun,
)
from companion.link import events as ev

ROOT = Path(__file__).resolve().parents[1]
CFG = load_config(ROOT / "configs" / "mock_case2.toml")
ZERO = (0.0, 0.0, 0.0)


def q_roll(deg: float) -> tuple[float, float, float, float]:
    a = math.radians(deg) / 2.0
    return (math.cos(a), math.sin(a), 0.0, 0.0)


class Vehicle:
    """State samples every 10 ms of a vehicle that follows the reference exactly, at ``roll``."""

    def __init__(self, cfg=CFG) -> None:
        self.core = FlightCore(cfg, FlightOptions(reference="builtin", duration_s=5.0))
        self.t_ms = 1000
        self.roll_deg = 0.0
        self.inputs: list[object] = []
        self.actions: list[object] = []

    def feed(self, event: object) -> list[object]:
        self.inputs.append(event)
        out = self.core.feed(event)
        self.actions += out
        return out

    def sample(self) -> list[object]:
        self.t_ms += 10
        p = ZERO
        if self.core.sub_phase == "spoolup":  # the thrust ramp lifts it off
            p = (0.0, 0.0, -0.1)
        elif self.core._app is not None:  # where the reference is: a perfect vehicle
            p = self.core._app.p_ned_m
        return (self.feed(ev.AttitudeQuaternion(self.t_ms, q_roll(self.roll_deg), ZERO))
                + self.feed(ev.LocalPosition(self.t_ms, p, ZERO)))

    def to_flying(self, steps: int = 60) -> None:
        self.feed(ev.AutopilotConnected(1, 1))
        while CommandAction("offboard") not in self.actions:
            self.sample()
        self.feed(ev.ModeChanged("AUTO.LOITER", "OFFBOARD", 6, 0))
        self.feed(ev.ArmedChanged(True))
        for _ in range(steps):
            self.sample()

    def until_finished(self) -> FinishedAction:
        """Samples until the run ends (the hand-over watches 2 x lookahead_s after the mode)."""
        for _ in range(100):
            ends = [a for a in self.sample() if isinstance(a, FinishedAction)]
            if ends:
                return ends[0]
        raise AssertionError("never finished")

    def setpoints(self) -> list[SetpointAction]:
        return [a for a in self.actions if isinstance(a, SetpointAction)]


def tripped(v: Vehicle, roll_deg: float = 41.0) -> list[object]:
    v.to_flying()
    assert v.core.trip is None and v.core.phase == "flying"
    v.roll_deg = roll_deg
    return v.sample()


def test_clean_flight_does_not_trip_and_reports_its_largest_tilt() -> None:
    v = Vehicle()
    v.to_flying(steps=300)
    assert v.core.trip is None and v.core.phase == "flying"
    s = v.core.summary()
    assert s["safety_trip"] is None and s["max_tilt_deg"] == pytest.approx(0.0, abs=1e-6)


def test_trip_sends_one_safe_setpoint_then_holds_and_sends_nothing_more() -> None:
    v = Vehicle()
    out = tripped(v)
    notes = [a for a in out if isinstance(a, NoteAction) and a.kind == "safety"]
    assert len(notes) == 1 and notes[0].text.startswith("safety: tilt 41.0 deg > 40 deg")
    sp = [a for a in out if isinstance(a, SetpointAction)]
    hover = CFG.vehicle.nominal_mass_kg * CFG.vehicle.gravity_m_s2 / CFG.vehicle.thrust_max_n
    assert sp == [SetpointAction(sp[0].t_s, ZERO, pytest.approx(hover), "safety")]
    assert out[-1] == CommandAction("hold") and v.core.phase == "holding"
    n = len(v.setpoints())
    v.roll_deg = 0.0
    for _ in range(100):  # a second of samples, well past the keep-alive period
        assert not any(isinstance(a, SetpointAction) for a in v.sample())
    assert len(v.setpoints()) == n
    v.feed(ev.ModeChanged("OFFBOARD", "AUTO.LOITER", 4, 3))
    t_mode = v.t_ms
    v.roll_deg = 43.0  # the rotation already commanded plays out: still counted
    end = v.until_finished()
    assert end == FinishedAction(
        False, "safety: tilt 41.0 deg > 40 deg; the autopilot holds (AUTO.LOITER)")
    watch_ms = 2000 * v.core.supervisor.lookahead_s
    assert watch_ms <= v.t_ms - t_mode <= watch_ms + 10
    s = v.core.summary()
    assert s["safety_trip"] == "tilt" and s["offboard_failsafes"] == 0
    assert s["max_tilt_deg"] == pytest.approx(43.0, abs=0.01)
    assert v.sample() == [] and len(v.setpoints()) == n


def test_rejected_hold_lands_and_still_fails_the_run() -> None:
    v = Vehicle()
    tripped(v)
    out = v.feed(ev.CommandAck(176, "MAV_CMD_DO_SET_MODE", 4, "MAV_RESULT_FAILED", False, 1))
    assert out[-1] == CommandAction("land")
    v.feed(ev.ModeChanged("OFFBOARD", "AUTO.LAND", 4, 6))
    end = v.until_finished()
    assert not end.ok and end.reason.startswith("safety: tilt") and "AUTO.LAND" in end.reason


def test_no_mode_change_within_the_timeout_lands() -> None:
    v = Vehicle()
    tripped(v)
    t0 = v.t_ms
    out: list[object] = []
    while CommandAction("land") not in out:
        out = v.sample()
        assert v.t_ms - t0 <= CFG.safety.hold_timeout_s * 1000 + 20
    assert v.t_ms - t0 >= CFG.safety.hold_timeout_s * 1000


def test_stop_request_while_handing_over_ends_without_landing_commands() -> None:
    v = Vehicle()
    tripped(v)
    out = v.feed(StopRequest("interrupted"))
    assert isinstance(out[-1], FinishedAction) and not out[-1].ok
    assert not any(isinstance(a, CommandAction) for a in out)


def test_tilt_after_auto_land_is_not_ours() -> None:
    for taken in (ev.CommandAck(176, "MAV_CMD_DO_SET_MODE", 0, "MAV_RESULT_ACCEPTED", True, 1),
                  ev.ModeChanged("OFFBOARD", "AUTO.LAND", 4, 6)):
        v = Vehicle()
        v.to_flying()
        v.feed(StopRequest("interrupted"))  # lands: AUTO.LAND commanded
        v.feed(taken)  # ... and PX4 took it
        v.roll_deg = 60.0
        v.sample()
        assert v.core.trip is None and v.core.summary()["max_tilt_deg"] < 1.0


def test_until_px4_takes_the_landing_the_tilt_is_still_ours() -> None:
    """The controller flies on until the AUTO.LAND is acknowledged or shown (core._land_not_taken),
    so the supervisor still guards it."""
    v = Vehicle()
    v.to_flying()
    v.feed(StopRequest("interrupted"))  # AUTO.LAND commanded, no answer yet
    v.roll_deg = 60.0
    v.sample()
    assert v.core.trip is not None and v.core.trip.reason == "tilt"
    assert v.core.summary()["max_tilt_deg"] == pytest.approx(60.0, abs=0.01)
    assert v.setpoints()[-1].cause == "safety"


def test_a_tripped_flight_reruns_to_the_same_setpoints() -> None:
    v = Vehicle()
    tripped(v)
    v.feed(ev.ModeChanged("OFFBOARD", "AUTO.LOITER", 4, 3))
    v.until_finished()
    again = [a for _, a in rerun(v.core.cfg, v.core.opt, [encode_input(e) for e in v.inputs])]
    assert again == v.setpoints() and again[-1].cause == "safety"
