"""Issue 14 items 4 and 7, sans-I/O: no arming without the target, and which landings are no
success (never tracked, interrupted).  Literal events in, actions out."""

from __future__ import annotations

from companion.config import replace_section
from companion.flight import (
    CommandAction,
    FinishedAction,
    FlightOptions,
    NoteAction,
    SetpointAction,
    StopRequest,
)
from companion.link import events as ev
from tests.test_flight import CFG, Script


def commands(s: Script) -> list[str]:
    return [a.name for a in s.actions if isinstance(a, CommandAction)]


def run_without_target(s: Script, samples: int) -> list[object]:
    s.feed(ev.AutopilotConnected(1, 1))
    out: list[object] = []
    for _ in range(samples):
        out += s.sample(target=False)
        if s.core.phase == "done":
            break
    return out


def test_no_target_reports_means_no_arming_and_a_one_line_reason() -> None:
    cfg = replace_section(CFG, "flight", target_timeout_s=2.0)
    s = Script(cfg=cfg)
    out = run_without_target(s, 1000)  # 10 s of autopilot time, 5 x the timeout
    assert commands(s) == []  # neither OFFBOARD nor arm was asked for
    assert s.core.phase == "done" and not s.core.armed
    end = [a for a in out if isinstance(a, FinishedAction)]
    assert len(end) == 1 and not end[0].ok
    assert "no target reports" in end[0].reason and "2 s" in end[0].reason
    assert "\n" not in end[0].reason
    waits = [a.text for a in out if isinstance(a, NoteAction) and "waiting up to 2 s" in a.text]
    assert len(waits) == 1 and "FOLLOW_TARGET (system 2)" in waits[0]


def test_the_wait_ends_at_the_timeout_in_autopilot_time() -> None:
    cfg = replace_section(CFG, "flight", target_timeout_s=1.0)
    s = Script(cfg=cfg)
    s.feed(ev.AutopilotConnected(1, 1))
    s.sample(target=False)  # the first state sample starts the wait (t = 1.01 s)
    t_start = s.t_ms
    while s.core.phase != "done":
        s.sample(target=False)
    assert s.t_ms - t_start == 1000


def test_a_late_target_within_the_timeout_lets_the_flight_go_on() -> None:
    s = Script()
    run_without_target(s, 300)  # 3 s without reports (timeout 10 s)
    assert s.core.phase == "target" and commands(s) == []
    s.until(lambda a: a == CommandAction("offboard"))
    assert s.core.phase == "offboard"


def test_builtin_reference_needs_no_target() -> None:
    s = Script(FlightOptions(reference="builtin", duration_s=1.0, settle_s=0.2))
    run_without_target(s, 200)
    assert "offboard" in commands(s)
    assert not any(isinstance(a, NoteAction) and "waiting up to" in a.text for a in s.actions)


def test_landing_after_an_approach_that_never_tracked_is_no_success() -> None:
    s = Script(FlightOptions(duration_s=1.0, settle_s=0.2, approach_timeout_s=0.5))
    s.to_flying()
    s.until(lambda a: a == CommandAction("land"))  # the climb alone outlasts 0.5 s
    out = s.feed(ev.ArmedChanged(False))
    assert isinstance(out[-1], FinishedAction) and not out[-1].ok
    assert "never tracked" in out[-1].reason
    assert s.core.summary()["landed"] is True


def test_interrupted_flight_lands_but_is_no_success() -> None:
    s = Script(FlightOptions(duration_s=30.0, settle_s=0.2))
    s.to_flying()
    s.until(lambda a: isinstance(a, NoteAction) and "tracking the target" in a.text)
    assert s.feed(StopRequest("interrupted"))[-1] == CommandAction("land")
    out = s.feed(ev.ArmedChanged(False))
    assert isinstance(out[-1], FinishedAction) and not out[-1].ok
    assert "interrupted" in out[-1].reason
    summary = s.core.summary()
    assert summary["interrupted"] is True and summary["landed"] is True


def test_a_stop_during_the_planned_landing_is_no_interruption() -> None:
    s = Script(FlightOptions(duration_s=1.0, settle_s=0.2))
    s.to_flying()
    s.until(lambda a: a == CommandAction("land"))
    s.feed(StopRequest("interrupted"))
    out = s.feed(ev.ArmedChanged(False))
    assert out[-1] == FinishedAction(True, "landed and disarmed")
    assert s.core.summary()["interrupted"] is False


def test_stop_before_take_off_is_an_interruption() -> None:
    s = Script()
    s.feed(ev.AutopilotConnected(1, 1))
    s.sample()
    s.feed(StopRequest("interrupted"))
    assert s.core.summary()["interrupted"] is True and not s.core.finished.ok


# ---------------------------------------------------------------- no --config: the mock only
MOCK_UID = int.from_bytes(b"MOCK", "big")


def mock_only_script() -> Script:
    return Script(FlightOptions(duration_s=1.0, settle_s=0.2, mock_only=True))


def test_without_config_the_autopilot_version_is_asked_on_connect() -> None:
    s = mock_only_script()
    assert s.feed(ev.AutopilotConnected(1, 1))[0] == CommandAction("version")
    assert "version" not in commands(Script())  # with a config nothing is asked
    plain = Script()
    plain.feed(ev.AutopilotConnected(1, 1))
    assert commands(plain) == []


def test_without_config_the_mock_is_flown() -> None:
    s = mock_only_script()
    s.feed(ev.AutopilotConnected(1, 1))
    s.feed(ev.AutopilotVersion(MOCK_UID, 0x010E0000))
    s.until(lambda a: a == CommandAction("offboard"))
    assert s.core.refused is None


def test_without_config_another_autopilot_is_refused_before_arming() -> None:
    s = mock_only_script()
    s.feed(ev.AutopilotConnected(1, 1))
    s.feed(ev.AutopilotVersion(0x1234ABCD, 0x010E0000))
    for _ in range(100):
        s.sample()
    assert commands(s) == ["version"] and s.core.phase == "done"  # refused at once
    assert s.core.refused is not None and "0x1234abcd" in s.core.refused
    assert "--config" in s.core.refused and "\n" not in s.core.refused


def test_without_config_an_autopilot_that_does_not_answer_is_refused() -> None:
    s = mock_only_script()
    s.feed(ev.AutopilotConnected(1, 1))
    for _ in range(700):  # 7 s > version_timeout_s (5 s)
        s.sample()
        if s.core.phase == "done":
            break
    assert set(commands(s)) == {"version"} and len(commands(s)) == 10  # again every 0.5 s
    assert s.core.refused is not None and "no AUTOPILOT_VERSION within 5 s" in s.core.refused


def test_without_config_a_lost_answer_is_asked_again_and_the_mock_flown() -> None:
    s = mock_only_script()
    s.feed(ev.AutopilotConnected(1, 1))
    for _ in range(70):  # 0.7 s: the first answer was lost
        s.sample()
    assert commands(s) == ["version", "version"]
    s.feed(ev.AutopilotVersion(MOCK_UID, 0x010E0000))
    s.until(lambda a: a == CommandAction("offboard"))
    assert s.core.refused is None


LAND_ACK = ev.CommandAck(176, "MAV_CMD_DO_SET_MODE", 0, "MAV_RESULT_ACCEPTED", True, 1, 1.0)


def _setpoint_gaps_ms(s: Script, start: int, stop: int) -> list[int]:
    stamps = [start] + [round(a.t_s * 1000) for a in s.actions[stop:]
                        if isinstance(a, SetpointAction)] + [s.t_ms]
    return [b - a for a, b in zip(stamps, stamps[1:])]


def test_setpoints_go_on_until_the_autopilot_takes_the_landing() -> None:
    """A lost DO_SET_MODE (or its ACK) is retried for longer than COM_OF_LOSS_T: PX4, still in
    OFFBOARD, must keep receiving setpoints meanwhile, or it failsafes (seen over 10 % loss)."""
    s = Script(FlightOptions(duration_s=1.0, settle_s=0.2))
    s.to_flying()
    s.until(lambda a: a == CommandAction("land"))
    t_land, n_land = s.t_ms, len(s.actions)
    for _ in range(150):  # 1.5 s: no ACK, no heartbeat in AUTO.LAND (all lost)
        s.sample()
    gaps = _setpoint_gaps_ms(s, t_land, n_land)
    assert len(gaps) > 1 and max(gaps) <= CFG.trigger.max_silence_s * 1000 + 10, gaps
    assert commands(s).count("land") >= 1 and s.core.phase == "landing"
    # no second landing asked for by the controller's own end-of-tracking check
    assert sum(1 for a in s.actions[n_land:] if isinstance(a, NoteAction)
               and "tracking done" in a.text) == 0


def test_no_setpoints_once_the_landing_is_accepted_or_shown() -> None:
    for taken in (LAND_ACK, ev.ModeChanged("OFFBOARD", "AUTO.LAND", 4, 6)):
        s = Script(FlightOptions(duration_s=1.0, settle_s=0.2))
        s.to_flying()
        s.until(lambda a: a == CommandAction("land"))
        s.feed(taken)
        n = len(s.actions)
        for _ in range(150):
            s.sample()
        assert not [a for a in s.actions[n:] if isinstance(a, SetpointAction)], taken


def test_a_stop_during_the_spool_up_sends_no_more_thrust_ramp() -> None:
    """On the ground (spool-up) an unanswered AUTO.LAND keeps PX4 in OFFBOARD with the entry
    setpoint (zero thrust), never with a thrust ramp that could lift the vehicle off."""
    s = Script(FlightOptions(duration_s=1.0, settle_s=0.2))
    s.to_flying()
    s.until(lambda a: isinstance(a, SetpointAction) and a.cause == "spoolup")
    assert s.core.sub_phase == "spoolup"
    s.feed(StopRequest("interrupted"))
    n = len(s.actions)
    for _ in range(100):  # 1 s, the land unanswered; the scripted vehicle stays on the ground
        s.p_ned_m = (0.0, 0.0, 0.0)
        s.sample()
    sent = [a for a in s.actions[n:] if isinstance(a, SetpointAction)]
    assert sent and all(a.cause == "entry" and a.thrust_norm == 0.0 for a in sent)
