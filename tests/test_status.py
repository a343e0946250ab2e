"""The live status line (companion/status.py): what it shows, in place on a terminal, plain
periodic lines otherwise, and the hook for fields measured elsewhere (issue 14 item 6)."""

from __future__ import annotations

import io
from types import SimpleNamespace

from companion.status import CLEAR, StatusLine, format_status, loop_fields


class Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self._tty = tty

    def isatty(self) -> bool:
        return self._tty


def test_nothing_known_is_an_empty_line() -> None:
    assert format_status({}) == ""


def test_fields_in_order_and_absent_ones_left_out() -> None:
    line = format_status({"phase": "flying/track", "mode": "OFFBOARD", "error_m": 0.0312,
                          "setpoints_per_s": 31.25, "link_share": None, "delay_ms": None})
    assert line == "flying/track, mode OFFBOARD, error 0.031 m, 31.2 setpoints/s"


def test_link_share_delay_and_any_other_hooked_field_are_shown() -> None:
    line = format_status({"phase": "flying/track", "link_share": 0.42, "delay_ms": 12.34,
                          "rtt_ms": 20.5})
    assert line == "flying/track, link 42 %, delay 12.3 ms, rtt_ms=20.5"


def test_plain_stream_gets_one_full_line_per_period() -> None:
    out = Stream(tty=False)
    s = StatusLine(out)
    for t in (0.0, 0.3, 0.99, 1.0, 1.5, 2.2):
        s.show(t, {"phase": "connect"})
    assert out.getvalue() == "companion: status connect\n" * 3
    assert CLEAR not in out.getvalue()


def test_terminal_line_is_rewritten_in_place_and_notes_go_above_it() -> None:
    out = Stream(tty=True)
    s = StatusLine(out)
    s.show(0.0, {"phase": "streams"})
    s.show(0.2, {"phase": "entry"})
    s.note("requesting OFFBOARD")
    s.close()  # nothing drawn since the note: nothing to clear
    text = out.getvalue()
    assert text == (f"{CLEAR}companion: streams{CLEAR}companion: entry"
                    f"{CLEAR}companion: requesting OFFBOARD\n")


def test_setpoint_rate_over_the_sliding_window() -> None:
    s = StatusLine(Stream(tty=False))
    assert s.rate(0.0, 0) is None
    for k in range(1, 31):  # 20 setpoints/s for 3 s, sampled every 0.1 s
        rate = s.rate(0.1 * k, 2 * k)
    assert rate is not None and abs(rate - 20.0) < 1e-6


def test_loop_fields_read_the_core_the_last_step_and_the_hook() -> None:
    core = SimpleNamespace(phase="flying", sub_phase="track", mode="OFFBOARD")
    loop = SimpleNamespace(core=core, last_signals={"e_p_m": (0.03, 0.04, 0.0)},
                           status_extra={"delay_ms": 8.0})
    f = loop_fields(loop)
    assert f["phase"] == "flying/track" and f["mode"] == "OFFBOARD"
    assert abs(f["error_m"] - 0.05) < 1e-12 and f["delay_ms"] == 8.0


def test_waiting_phases_say_what_they_wait_for() -> None:
    core = SimpleNamespace(phase="target", sub_phase="", mode="HOLD")
    loop = SimpleNamespace(core=core, last_signals=None, status_extra={})
    assert format_status(loop_fields(loop)) == "waiting for the target, mode HOLD"
