"""COMMAND_LONG protocol: retries until a final COMMAND_ACK, one command per id on the wire.

Why per command id: COMMAND_ACK identifies the command only by its id, so two
outstanding commands with the same id (several SET_MESSAGE_INTERVAL requests, say)
could not be told apart. Commands of one id therefore queue behind each other; an
intent that supersedes the previous one (arm, then disarm) replaces the queue instead.

Duplicate ACKs: PX4 answers one DO_SET_MODE with two identical COMMAND_ACKs (measured on PX4
SITL, 2 ms apart).  The first is final and ends the command; the second finds nothing pending.
:meth:`Commander.is_duplicate` recognises it (same command, same result, within a window of
the final one) so the session can drop it quietly instead of counting an ``unexpected_ack``.

Sans-I/O like the session: methods take ``now_s`` and return the COMMAND_LONG messages
to transmit and the events to report; nothing is sent from here.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from companion.link import events as ev
from companion.link.codec import dialect

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5


def command_name(command: int) -> str:
    """``MAV_CMD_...`` name of a command id (or ``"MAV_CMD_<id>"``)."""
    entry = dialect.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD_{command}"


def result_name(result: int) -> str:
    """``MAV_RESULT_...`` name of a result code (or ``"MAV_RESULT_<code>"``)."""
    entry = dialect.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT_{result}"


@dataclass(slots=True)
class PendingCommand:
    """A command waiting for its final COMMAND_ACK (internal, mutable by design)."""

    command: int
    params: tuple[float, ...]  # 7 values
    attempts: int = 0
    next_send_s: float = float("-inf")
    in_progress_deadline_s: float | None = None


@dataclass(slots=True)
class Commander:
    """Pending commands to one target component, with retry timing (seconds)."""

    target_system: int
    target_component: int
    retry_s: float = 0.5
    attempts: int = 5
    in_progress_timeout_s: float = 5.0
    duplicate_window_s: float = 1.0  # an ACK repeating a final one this soon is a duplicate, s
    queues: dict[int, deque[PendingCommand]] = field(default_factory=dict)
    finals: dict[int, tuple[int, float]] = field(default_factory=dict)  # command -> (result, at s)

    def submit(
        self, command: int, params: Sequence[float], now_s: float, *, replace: bool = True
    ) -> list[Any]:
        """Queue a command; return what to transmit now (nothing if it waits its turn)."""
        padded = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        queue = self.queues.setdefault(command, deque())
        if replace:
            queue.clear()
        cmd = PendingCommand(command, padded)
        queue.append(cmd)
        return [self._transmit(cmd, now_s)] if queue[0] is cmd else []

    def on_ack(self, command: int, result: int, now_s: float) -> tuple[list[ev.Event], list[Any]]:
        """Handle a COMMAND_ACK addressed to us; return (events, messages to transmit)."""
        queue = self.queues.get(command)
        if not queue:
            return [], []
        if result == MAV_RESULT_IN_PROGRESS:
            queue[0].in_progress_deadline_s = now_s + self.in_progress_timeout_s
            return [], []
        return self._finish(command, result, now_s)

    def expects(self, command: int) -> bool:
        """True if a command with this id is waiting for its ACK."""
        return bool(self.queues.get(command))

    def is_duplicate(self, command: int, result: int, now_s: float) -> bool:
        """True if this ACK repeats the final ACK of ``command`` (same result) within the window.

        Only meaningful when nothing of that id is pending (:meth:`expects` is False); an ACK
        with another result, or later than the window, is no duplicate.
        """
        final = self.finals.get(command)
        return final is not None and final[0] == result and \
            0.0 <= now_s - final[1] <= self.duplicate_window_s

    def tick(self, now_s: float) -> tuple[list[ev.Event], list[Any]]:
        """Retransmit due commands, time out exhausted ones."""
        events: list[ev.Event] = []
        msgs: list[Any] = []
        for command in list(self.queues):
            cmd = self.queues[command][0]
            if cmd.in_progress_deadline_s is not None:
                due = now_s >= cmd.in_progress_deadline_s
            else:
                due = now_s >= cmd.next_send_s and cmd.attempts >= self.attempts
                if not due and now_s >= cmd.next_send_s:
                    msgs.append(self._transmit(cmd, now_s))
            if due:
                e, m = self._finish(command, None, now_s)
                events += e
                msgs += m
        return events, msgs

    def pending(self, command: int) -> int:
        return len(self.queues.get(command, ()))

    def cancel(self, command: int) -> None:
        self.queues.pop(command, None)

    def clear(self) -> None:
        self.queues.clear()
        self.finals.clear()

    def _transmit(self, cmd: PendingCommand, now_s: float) -> Any:
        msg = dialect.MAVLink_command_long_message(
            self.target_system,
            self.target_component,
            cmd.command,
            min(cmd.attempts, 255),  # confirmation: 0 first, +1 per retransmission
            *cmd.params,
        )
        cmd.attempts += 1
        cmd.next_send_s = now_s + self.retry_s
        return msg

    def _finish(self, command: int, result: int | None, now_s: float) -> tuple[list[ev.Event], list[Any]]:
        queue = self.queues[command]
        cmd = queue.popleft()
        name = command_name(command)
        event: ev.Event
        if result is None:
            event = ev.CommandTimeout(command, name, cmd.attempts, cmd.params[0])
        else:
            self.finals[command] = (result, now_s)
            event = ev.CommandAck(
                command, name, result, result_name(result),
                result == MAV_RESULT_ACCEPTED, cmd.attempts, cmd.params[0],
            )
        if not queue:
            del self.queues[command]
            return [event], []
        return [event], [self._transmit(queue[0], now_s)]
