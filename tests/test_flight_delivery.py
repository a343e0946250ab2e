"""Resend on a missing ATTITUDE_TARGET echo: the guard alone, a synthetic lossy link, the core."""

from __future__ import annotations

import numpy as np
import pytest

from companion.flight.delivery import ECHO_PERIOD_S, DeliveryGuard, as_float32
from companion.link import events as ev
from tests.test_flight import Script


def test_no_echo_ever_seen_no_resend() -> None:
    g = DeliveryGuard(0.05, 2, 0.5)
    g.on_send(0.0, (0.1, 0.2, 0.3), False)
    assert not g.due(5.0)


def test_unconfirmed_setpoint_is_resent_after_rtt_plus_echo_period_plus_margin() -> None:
    g = DeliveryGuard(0.05, 2, 0.5, rtt_s=0.1)
    g.on_send(0.0, (0.1, 0.2, 0.3), False)
    g.on_echo((0.1, 0.2, 0.3))  # guard armed
    g.on_send(1.0, (0.4, 0.5, 0.6), False)
    g.on_echo((0.1, 0.2, 0.3))  # the echo of the one before: not a confirmation
    assert not g.due(1.0 + 0.1 + ECHO_PERIOD_S + 0.04)
    assert g.due(1.0 + 0.1 + ECHO_PERIOD_S + 0.05)


def test_matching_echo_confirms_in_float32() -> None:
    g = DeliveryGuard(0.05, 2, 0.5)
    g.on_send(0.0, (0.1, 0.2, 0.3), False)
    g.on_echo(as_float32((0.1, 0.2, 0.3)))
    assert g.confirmed and g.echoes_matched == 1 and not g.due(10.0)


def test_attempts_are_capped_until_the_link_starves() -> None:
    g = DeliveryGuard(0.0, 1, 0.5)
    g.on_send(0.9, (0.1, 0.0, 0.0), False)
    g.on_echo((0.1, 0.0, 0.0))  # confirmed: sent at 0.9
    g.on_send(1.0, (0.2, 0.0, 0.0), False)
    assert g.due(1.1)
    g.resent()
    g.on_send(1.1, (0.2, 0.0, 0.0), True)
    assert not g.due(1.3)  # one attempt used, the link worked 0.4 s ago
    assert g.due(1.4)  # 0.5 s without a confirmation: no limit


def test_an_echo_of_a_superseded_setpoint_says_when_the_link_last_worked() -> None:
    """Events faster than the round trip: the echo names a setpoint sent before the newest."""
    g = DeliveryGuard(0.05, 2, 0.5, rtt_s=0.13)
    for k in range(10):  # 20 per second
        g.on_send(0.05 * k, (0.1 * k, 0.0, 0.0), False)
    g.on_echo((0.1 * 7, 0.0, 0.0))  # setpoint 7 (sent at 0.35) arrived; 8 and 9 are on the way
    assert g.confirmed_t_s == pytest.approx(0.35) and not g.confirmed and g.echoes_matched_older == 1
    assert not g.keepalive_due(0.5)
    g.on_echo((0.1 * 2, 0.0, 0.0))  # an older one still: it says nothing newer
    assert g.confirmed_t_s == pytest.approx(0.35)


def test_of_equal_rates_the_oldest_send_is_taken() -> None:
    g = DeliveryGuard(0.05, 2, 0.5)
    g.on_send(0.0, (0.3, 0.0, 0.0), False)
    g.on_send(0.2, (0.3, 0.0, 0.0), True)  # a resend of it
    g.on_send(0.3, (0.5, 0.0, 0.0), False)
    g.on_echo((0.3, 0.0, 0.0))
    assert g.confirmed_t_s == 0.0  # never later than the truth


def test_an_echo_of_a_setpoint_older_than_com_of_loss_t_is_not_matched() -> None:
    g = DeliveryGuard(0.05, 2, 0.5)
    g.on_send(0.0, (0.3, 0.0, 0.0), False)
    g.on_send(1.5, (0.5, 0.0, 0.0), False)
    g.on_echo((0.3, 0.0, 0.0))
    assert g.confirmed_t_s is None and g.recent == [(as_float32((0.5, 0.0, 0.0)), 1.5)]


def test_loss_estimate_brings_the_keepalive_forward() -> None:
    g = DeliveryGuard(0.05, 2, 0.5, rtt_s=0.06)
    g.on_send(0.0, (0.1, 0.0, 0.0), False)
    g.on_echo((0.1, 0.0, 0.0))
    assert not g.keepalive_due(0.45)  # little loss: the 0.5 s keep-alive is soon enough
    g.loss = 0.3
    assert g.keepalive_due(0.25)  # eight attempts 0.1 s apart must fit before 1 s


def max_arrival_gap_s(loss: float, seed: int, guard: bool, duration_s: float = 300.0,
                      one_way_s: float = 0.03) -> float:
    """A flight loop at 100 Hz sending on events (~4/s) and keep-alives (0.5 s) over a link
    that loses each frame with ``loss``; the autopilot echoes each new arrival at its next
    10 Hz slot.  Returns the longest time between two setpoint arrivals (what COM_OF_LOSS_T
    measures)."""
    rng = np.random.default_rng(seed)
    g = DeliveryGuard(0.05, 2 if guard else 0, 0.5, rtt_s=2 * one_way_s)
    in_flight: list[tuple[float, str, tuple[float, float, float]]] = []  # (arrive, kind, rates)
    last_tx, held = 0.0, (0.0, 0.0, 0.0)
    arrivals = [0.0]
    newest: tuple[float, float, float] | None = None
    next_slot, echoed = 0.0, True
    for k in range(int(duration_s / 0.01)):
        t = k * 0.01
        for item in [x for x in in_flight if x[0] <= t]:
            in_flight.remove(item)
            if item[1] == "setpoint":
                arrivals.append(item[0])
                newest, echoed = item[2], False
            else:
                g.on_echo(item[2])
        if t >= next_slot:
            next_slot += ECHO_PERIOD_S
            if not echoed and newest is not None:
                echoed = True
                if rng.random() >= loss:
                    in_flight.append((t + one_way_s, "echo", newest))
        cause = ""
        if rng.random() < 0.04:
            cause, held = "trigger", tuple(rng.normal(0, 1, 3))  # type: ignore[assignment]
        elif t - last_tx >= 0.5 or g.keepalive_due(t):
            cause = "keepalive"
        elif g.due(t):
            cause = "resend"
            g.resent()
        if cause:
            g.on_send(t, held, cause == "resend")
            last_tx = t
            if rng.random() >= loss:
                in_flight.append((t + one_way_s, "setpoint", as_float32(held)))
    return float(np.max(np.diff(arrivals)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_resend_keeps_setpoints_arriving_within_1_s_at_10_percent_loss(seed: int) -> None:
    assert max_arrival_gap_s(0.1, seed, guard=True) < 1.0


def test_without_resend_a_keep_alive_alone_lets_1_s_pass_at_10_percent_loss() -> None:
    assert max(max_arrival_gap_s(0.1, s, guard=False) for s in range(3)) >= 1.0


def test_core_resends_the_held_setpoint_when_its_echo_is_missing() -> None:
    s = Script()
    s.to_flying()
    # fly until a setpoint goes out, confirm it by echo, then let the next one go unanswered
    sent = []
    for _ in range(2000):
        out = s.sample()
        sent += [a for a in out if type(a).__name__ == "SetpointAction"]
        if sent:
            break
    s.feed(ev.AttitudeTargetEcho(s.t_ms, as_float32(sent[-1].omega_frd_rad_s), 0.5))
    s.feed(ev.LinkTiming(0.02, 0.02, 0.02, 1.0, 1.0, 0.01, "filter"))
    before = len([a for a in s.actions if type(a).__name__ == "SetpointAction"])
    resends = []
    for _ in range(300):
        out = s.sample()
        sps = [a for a in out if type(a).__name__ == "SetpointAction"]
        resends += [a for a in sps if a.cause == "resend"]
        if resends:
            break
    assert resends, "no resend without an echo"
    sps = [a for a in s.actions if type(a).__name__ == "SetpointAction"][before - 1:]
    last_new = [a for a in sps if a.cause != "resend"][-1]
    assert resends[0].omega_frd_rad_s == last_new.omega_frd_rad_s
    assert resends[0].t_s - last_new.t_s >= 0.02 + ECHO_PERIOD_S + 0.05 - 1e-9
    assert s.core.summary()["resends"] >= 1


def test_the_timeout_waits_one_echo_period_of_the_rate_asked_for() -> None:
    g = DeliveryGuard(0.05, 2, 0.5, rtt_s=0.1, echo_period_s=0.2)
    g.on_send(0.0, (0.1, 0.2, 0.3), False)
    g.on_echo((0.1, 0.2, 0.3))
    g.on_send(1.0, (0.4, 0.5, 0.6), False)
    assert not g.due(1.0 + 0.1 + 0.2 + 0.04)  # a 10 Hz guard would resend here already
    assert g.due(1.0 + 0.1 + 0.2 + 0.05)


def test_the_echo_period_is_the_planned_rate_only_when_a_plan_asks_for_it() -> None:
    from companion.config import load_config, replace_section
    from companion.config_files import resolve_config
    from companion.flight.delivery import echo_period_s

    cfg = load_config(resolve_config("mock_case2"))
    assert echo_period_s(cfg.link) == ECHO_PERIOD_S  # no capacity: PX4's own 10 Hz streams
    five = replace_section(cfg, "link", echo_hz=5.0)
    assert echo_period_s(five.link) == ECHO_PERIOD_S
    planned = replace_section(five, "link", capacity_bytes_s=5760.0)
    assert echo_period_s(planned.link) == pytest.approx(0.2)
