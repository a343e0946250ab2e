"""The flight core moves on PX4's ACCEPTED COMMAND_ACKs, and the heartbeat still has the last word.

Sans-I/O: literal session events in, actions out.  PX4 acknowledges DO_SET_MODE and the arm
command at once but shows the new state only in its next 1 Hz HEARTBEAT; waiting for the
heartbeat cost about 2 s of the 3 s from the first heartbeat to armed (issue 12).
"""

from __future__ import annotations

from pathlib import Path

from companion.config import load_config, replace_section
from companion.flight import (
    CommandAction,
    FinishedAction,
    FlightCore,
    FlightOptions,
    SetpointAction,
)
from companion.link import events as ev

ROOT = Path(__file__).resolve().parents[1]
Q_LEVEL = (1.0, 0.0, 0.0, 0.0)
OFFBOARD_ACK = ev.CommandAck(176, "MAV_CMD_DO_SET_MODE", 0, "MAV_RESULT_ACCEPTED", True, 1, 1.0)
ARM_ACK = ev.CommandAck(400, "MAV_CMD_COMPONENT_ARM_DISARM", 0, "MAV_RESULT_ACCEPTED", True, 1, 1.0)
DISARM_ACK = ev.CommandAck(400, "MAV_CMD_COMPONENT_ARM_DISARM", 0, "MAV_RESULT_ACCEPTED", True, 1,
                           0.0)
TO_OFFBOARD = ev.ModeChanged("AUTO.LOITER", "OFFBOARD", 6, 0)


class Driver:
    """A core fed by an autopilot that streams level, still state every 10 ms (builtin reference)."""

    def __init__(self, **options: object) -> None:
        cfg = load_config(ROOT / "configs" / "mock_case2.toml")
        # the scripted vehicle never moves, so its body rates saturate and the safety supervisor
        # would (rightly) trip: off here, where only the phases matter
        cfg = replace_section(cfg, "safety", saturation_fraction=2.0)
        opts = {"reference": "builtin", "duration_s": 1.0} | options
        self.core = FlightCore(cfg, FlightOptions(**opts))  # type: ignore[arg-type]
        self.t_ms = 1000
        self.actions: list[object] = []

    def feed(self, event: object) -> list[object]:
        out = self.core.feed(event)
        self.actions += out
        return out

    def sample(self) -> list[object]:
        self.t_ms += 10
        out = self.feed(ev.AttitudeQuaternion(self.t_ms, Q_LEVEL, (0.0, 0.0, 0.0)))
        return out + self.feed(ev.LocalPosition(self.t_ms, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))

    def to_offboard_request(self) -> None:
        self.feed(ev.AutopilotConnected(1, 1))
        for _ in range(1000):
            if CommandAction("offboard") in self.sample():
                return
        raise AssertionError("no OFFBOARD request")

    def samples(self, n: int) -> list[object]:
        return [a for _ in range(n) for a in self.sample()]


def test_accepted_offboard_ack_arms_at_once_without_the_heartbeat() -> None:
    d = Driver()
    d.to_offboard_request()
    assert d.feed(OFFBOARD_ACK)[-1] == CommandAction("arm")
    assert d.core.phase == "arming"


def test_accepted_arm_ack_takes_off_after_px4s_motor_idle_without_the_heartbeat() -> None:
    d = Driver(arm_idle_s=0.5)
    d.to_offboard_request()
    d.feed(OFFBOARD_ACK)
    t_ack = d.t_ms
    d.feed(ARM_ACK)
    assert d.core.phase == "arming" and d.core.armed
    idle = []
    while d.core.phase == "arming":
        idle += [a for a in d.sample() if isinstance(a, SetpointAction)]
        assert d.t_ms - t_ack <= 600, "never took off"
    # PX4's motors idle for COM_SPOOLUP_TIME after arming: zero thrust until then, then take-off
    assert d.t_ms - t_ack >= 500
    assert {a.cause for a in idle[:-1]} == {"entry"} and all(a.thrust_norm == 0.0 for a in idle[:-1])
    assert idle[-1].cause != "entry"  # the take-off's first command


def test_an_armed_heartbeat_during_the_motor_idle_does_not_shorten_it() -> None:
    d = Driver(arm_idle_s=0.5)
    d.to_offboard_request()
    d.feed(OFFBOARD_ACK)
    d.feed(ARM_ACK)
    d.feed(TO_OFFBOARD)
    d.feed(ev.ArmedChanged(True))
    assert d.core.phase == "arming"
    d.samples(45)
    assert d.core.phase == "arming"
    d.samples(10)
    assert d.core.phase == "flying"


def test_heartbeats_that_confirm_the_acks_change_nothing() -> None:
    d = Driver(duration_s=100.0, arm_idle_s=0.0)
    d.to_offboard_request()
    d.feed(OFFBOARD_ACK)
    d.feed(ARM_ACK)
    later = d.feed(TO_OFFBOARD) + d.feed(ev.ArmedChanged(True)) + d.samples(700)  # 7 s
    assert not [a for a in later if isinstance(a, (CommandAction, FinishedAction))]
    assert d.core.phase == "flying" and d.core.offboard_failsafes == 0


def test_heartbeat_first_still_works_and_a_late_ack_is_ignored() -> None:
    d = Driver()
    d.to_offboard_request()
    assert d.feed(TO_OFFBOARD)[-1] == CommandAction("arm")
    assert not [a for a in d.feed(OFFBOARD_ACK) if isinstance(a, CommandAction)]  # no second arm
    d.feed(ev.ArmedChanged(True))
    assert d.core.phase == "flying"
    assert not d.feed(ARM_ACK)


def test_a_disarm_ack_never_starts_the_flight() -> None:
    d = Driver()
    d.to_offboard_request()
    d.feed(OFFBOARD_ACK)
    d.feed(DISARM_ACK)
    d.samples(200)
    assert d.core.phase == "arming" and not d.core.armed


def test_an_offboard_ack_outside_the_request_does_nothing() -> None:
    d = Driver()
    d.feed(ev.AutopilotConnected(1, 1))
    d.samples(5)  # streaming entry setpoints, nothing requested yet
    assert d.core.phase == "entry"
    assert not [a for a in d.feed(OFFBOARD_ACK) if isinstance(a, CommandAction)]
    assert d.core.phase == "entry"


def test_heartbeat_in_another_mode_after_the_offboard_ack_is_a_failsafe() -> None:
    d = Driver()
    d.to_offboard_request()
    d.feed(OFFBOARD_ACK)
    d.feed(ARM_ACK)
    d.samples(110)  # past the motor idle: flying
    assert d.core.phase == "flying"
    out = d.feed(ev.ModeChanged("AUTO.LOITER", "AUTO.RTL", 4, 5))
    (end,) = [a for a in out if isinstance(a, FinishedAction)]
    assert not end.ok and "left OFFBOARD for AUTO.RTL" in end.reason
    assert d.core.offboard_failsafes == 1
    assert not d.samples(10)  # nothing is sent any more


def test_armed_heartbeat_still_in_the_old_mode_contradicts_the_acks() -> None:
    d = Driver()
    d.to_offboard_request()
    d.feed(OFFBOARD_ACK)
    d.feed(ARM_ACK)
    d.samples(3)
    out = d.feed(ev.ArmedChanged(True))  # mode unchanged (AUTO.LOITER), no ModeChanged
    (end,) = [a for a in out if isinstance(a, FinishedAction)]
    assert not end.ok and "not the OFFBOARD" in end.reason
    assert not d.samples(10)


def test_no_heartbeat_confirming_the_acks_within_confirm_s_ends_the_run() -> None:
    d = Driver(confirm_s=2.0)
    d.to_offboard_request()
    t_ack = d.t_ms
    d.feed(OFFBOARD_ACK)
    d.feed(ARM_ACK)
    ends = []
    while not ends:
        ends = [a for a in d.sample() if isinstance(a, FinishedAction)]
        assert d.t_ms - t_ack <= 2100, "never ended"
    assert d.t_ms - t_ack >= 2000
    assert not ends[0].ok and "no heartbeat showed" in ends[0].reason


def test_offboard_confirmed_but_arm_never_shown_ends_the_run() -> None:
    d = Driver(confirm_s=2.0)
    d.to_offboard_request()
    d.feed(OFFBOARD_ACK)
    d.feed(TO_OFFBOARD)
    d.feed(ARM_ACK)
    out = d.samples(250)
    (end,) = [a for a in out if isinstance(a, FinishedAction)]
    assert "arm accepted by COMMAND_ACK" in end.reason and "armed" in end.reason
