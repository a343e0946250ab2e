"""Event-trigger rule (36) and the transmission policy."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.core.trigger import TriggerParams, decide, trigger_value

PAPER = TriggerParams(0.5, 0.7, 0.7, 1.3)
FIXED = TriggerParams(0.0, 0.0, 0.0, 1.3)


def test_first_call_always_transmits():
    assert decide(PAPER, 0.0, None, 0.0, 0.0) == "initial"


def test_nothing_due_is_silence():
    assert decide(PAPER, 1.0, 0.9, 0.5, 0.0) == ""


@given(st.floats(0, 10), st.floats(0, 10), st.floats(0, 10), st.floats(0, 1))
def test_theta_zero_is_the_fixed_threshold_of_remark_6(b, ep, ev, s):
    """theta = 0: fires exactly when ||b|| >= 1 / sqrt(y), whatever the errors."""
    v = trigger_value(FIXED, b * b, ep * ep, ev * ev, s * s)
    assert v == pytest.approx(b * b * 1.3)
    fired = decide(FIXED, 0.1, 0.0, v, 0.0) == "trigger"
    if abs(b - 1.0 / math.sqrt(1.3)) > 1e-9:
        assert fired == (b >= 1.0 / math.sqrt(1.3))


def test_threshold_shrinks_as_errors_grow():
    small = trigger_value(PAPER, 0.5, 0.0, 0.0, 0.0)
    large = trigger_value(PAPER, 0.5, 1.0, 1.0, 0.5)
    assert small < 1.0 <= large


def test_keepalive_after_max_silence():
    p = TriggerParams(0.5, 0.7, 0.7, 1.3, max_silence_s=0.5)
    assert decide(p, 0.499, 0.0, 0.0, 0.0) == ""
    assert decide(p, 0.5, 0.0, 0.0, 0.0) == "keepalive"


def test_thrust_term_only_when_enabled():
    off = TriggerParams(0.5, 0.7, 0.7, 1.3, thrust_deviation_n=0.0)
    on = TriggerParams(0.5, 0.7, 0.7, 1.3, thrust_deviation_n=0.2)
    assert decide(off, 0.1, 0.0, 0.0, 5.0) == ""
    assert decide(on, 0.1, 0.0, 0.0, 0.19) == ""
    assert decide(on, 0.1, 0.0, 0.0, 0.2) == "thrust"
    assert decide(on, 0.1, 0.0, 2.0, 0.2) == "trigger"  # the paper's rule has precedence


def test_periodic_ignores_the_rule():
    p = TriggerParams(0.5, 0.7, 0.7, 1.3, periodic=True, period_s=0.02)
    assert decide(p, 0.019, 0.0, 100.0, 0.0) == ""
    assert decide(p, 0.02, 0.0, 0.0, 0.0) == "periodic"
