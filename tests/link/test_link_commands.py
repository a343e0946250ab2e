"""Commander: queueing per command id, retries, final and in-progress ACKs."""

from __future__ import annotations

from companion.link import events as ev
from companion.link.commands import Commander, command_name, result_name


def test_nothing_pending_means_nothing_to_do() -> None:
    commander = Commander(1, 1)
    assert commander.tick(10.0) == ([], [])
    assert commander.on_ack(400, 0, 0.0) == ([], [])


def test_same_id_commands_queue_and_go_out_one_after_another() -> None:
    commander = Commander(1, 1)
    first = commander.submit(511, (32, 10_000), 0.0, replace=False)
    second = commander.submit(511, (31, 10_000), 0.0, replace=False)
    assert [m.param1 for m in first] == [32] and second == []
    events, msgs = commander.on_ack(511, 0, 0.1)
    assert [e.param1 for e in events] == [32.0] and [m.param1 for m in msgs] == [31]
    assert commander.pending(511) == 1


def test_replace_drops_the_queue() -> None:
    commander = Commander(1, 1)
    commander.submit(400, (1,), 0.0)
    (msg,) = commander.submit(400, (0,), 0.1)
    assert msg.param1 == 0 and commander.pending(400) == 1


def test_retries_carry_increasing_confirmation_then_time_out() -> None:
    commander = Commander(1, 1, retry_s=0.5, attempts=3)
    sent = commander.submit(176, (1, 6), 0.0)
    events: list = []
    for t in (0.4, 0.5, 0.9, 1.0, 1.4, 1.5):
        e, m = commander.tick(t)
        events += e
        sent += m
    assert [m.confirmation for m in sent] == [0, 1, 2]
    assert events == [ev.CommandTimeout(176, "MAV_CMD_DO_SET_MODE", 3, 1.0)]


def test_in_progress_extends_the_wait() -> None:
    commander = Commander(1, 1, in_progress_timeout_s=2.0)
    commander.submit(400, (1,), 0.0)
    assert commander.on_ack(400, 5, 0.1) == ([], [])
    assert commander.tick(2.0) == ([], [])
    events, _ = commander.tick(2.2)
    assert isinstance(events[0], ev.CommandTimeout)


def test_names() -> None:
    assert command_name(400) == "MAV_CMD_COMPONENT_ARM_DISARM"
    assert result_name(2) == "MAV_RESULT_DENIED"
    assert command_name(65000) == "MAV_CMD_65000" and result_name(200) == "MAV_RESULT_200"
