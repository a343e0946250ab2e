"""The safety supervisor and its handover, sans-I/O: literal states and events in, trips out."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.config import SafetyConfig
from companion.flight.inputs import CommandAction, NoteAction
from companion.flight.supervisor import Handover, Supervisor, tilt_rad, tilt_rate_rad_s
from companion.frames import rotation_from_q_wxyz
from companion.link import events as ev

CFG = SafetyConfig()  # the defaults: 40 / 45 deg, 0.15 s, 0.05 s, 50 % of 1 s, 3 m, x2.5
LIM = 3.5  # rate limit, rad/s
DT = 0.01  # control step, s
ZERO = (0.0, 0.0, 0.0)


def roll(deg: float):
    """R body -> NED for a roll of ``deg`` about body x."""
    a = math.radians(deg) / 2.0
    return rotation_from_q_wxyz((math.cos(a), math.sin(a), 0.0, 0.0))


LEVEL = roll(0.0)


def fly(sup: Supervisor, n: int, *, r=LEVEL, omega=ZERO, cmd=ZERO, e_p=(0.01, 0.0, 0.0),
        t0: float = 0.0):
    """``n`` steps of DT with a constant state (or callables of the step index); first trip."""
    def at(x, i):
        return x(i) if callable(x) else x
    for i in range(n):
        trip = sup.check(t0 + i * DT, at(r, i), at(omega, i), at(cmd, i), LIM, at(e_p, i))
        if trip is not None:
            return trip
    return None


def test_clean_hover_never_trips() -> None:
    sup = Supervisor(CFG)
    assert fly(sup, 1000, e_p=lambda i: (0.02 * math.sin(i * DT), 0.01, 0.0)) is None
    assert sup.tripped is None


CASES = {
    # reason: (state of the steps, the value the trip reports: low, high), limit
    "tilt": (dict(r=roll(41.0)), (40.9, 41.1), CFG.max_tilt_deg),
    # a command the vehicle cannot follow (no rate limit of ours): never sent
    "rate_command": (dict(cmd=(0.0, -12.0, 0.0)), (12.0, 12.0), CFG.max_command_rad_s),
    # 20 deg and rolling further at 3.5 rad/s: 20 + 3.5 x 0.15 s = 50 deg
    "tilt_predicted": (dict(r=roll(20.0), omega=(3.5, 0.0, 0.0), cmd=(3.5, 0.0, 0.0)),
                       (50.0, 50.2), CFG.predicted_tilt_deg),
    # two steps in three at the limit
    "rate_saturation": (dict(cmd=lambda i: (LIM if i % 3 else 0.0, 0.0, 0.0)), (0.66, 0.67),
                        CFG.saturation_fraction),
    "tracking_error": (dict(e_p=(3.1, 0.0, 0.0)), (3.1, 3.1), CFG.max_error_m),
    # growing as exp(2.5 t): x3.5 per half window of 0.5 s; trips as soon as the ratio passes 2.5
    "divergence": (dict(e_p=lambda i: (0.05 * math.exp(2.5 * i * DT), 0.0, 0.0)), (2.5, 3.5),
                   CFG.divergence_ratio),
}


@pytest.mark.parametrize("reason", list(CASES))
def test_each_limit_trips_with_its_own_reason(reason: str) -> None:
    state, (low, high), limit = CASES[reason]
    trip = fly(Supervisor(CFG), 400, **state)
    assert trip is not None and trip.reason == reason
    assert low - 1e-9 <= trip.value <= high + 1e-9 and trip.limit == limit
    assert trip.text.startswith("safety: ") and "\n" not in trip.text


def test_commands_in_the_pipe_count_before_the_vehicle_rotates() -> None:
    """Not rotating yet, commanded 3.5 rad/s further: the 0.05 s delay and a step add 12 deg."""
    trip = fly(Supervisor(CFG), 10, r=roll(38.0), cmd=(3.5, 0.0, 0.0))
    assert trip is not None and trip.reason == "tilt_predicted" and trip.t_s < 0.05
    assert 45.0 < trip.value <= 38.0 + math.degrees(3.5 * (0.05 + DT)) + 1e-6
    assert fly(Supervisor(CFG), 100, r=roll(32.0), cmd=(3.5, 0.0, 0.0)) is None


def test_rotating_back_to_level_does_not_trip() -> None:
    assert fly(Supervisor(CFG), 100, r=roll(35.0), omega=(-3.5, 0.0, 0.0),
               cmd=(-3.5, 0.0, 0.0)) is None


def test_a_ramp_from_zero_is_no_divergence() -> None:
    """||e_p|| rising at 1 m/s from 0 to 2.9 m (a vehicle left behind by a climbing reference)."""
    assert fly(Supervisor(CFG), 290, e_p=lambda i: (i * DT, 0.0, 0.0)) is None


def test_saturation_needs_a_full_window() -> None:
    sup = Supervisor(CFG)
    assert fly(sup, 99, cmd=(LIM, 0.0, 0.0)) is None  # 0.98 s of a 1 s window
    assert fly(sup, 2, cmd=(LIM, 0.0, 0.0), t0=0.99) is not None


def test_non_finite_output_trips() -> None:
    trip = fly(Supervisor(CFG), 1, e_p=(math.nan, 0.0, 0.0))
    assert trip is not None and trip.reason == "non_finite"


def test_trips_once() -> None:
    sup = Supervisor(CFG)
    first = fly(sup, 5, r=roll(50.0))
    assert first is not None and sup.tripped == first
    assert fly(sup, 50, r=roll(60.0), t0=1.0) is None  # None for ever after
    assert sup.tripped == first


def test_huge_limits_switch_it_off() -> None:
    off = SafetyConfig(max_tilt_deg=1e9, predicted_tilt_deg=1e9, saturation_fraction=2.0,
                       max_error_m=1e9, divergence_ratio=1e9, max_command_rad_s=1e9)
    assert fly(Supervisor(off), 300, r=roll(170.0), omega=(9.0, 0.0, 0.0), cmd=(50.0, 0, 0),
               e_p=lambda i: (math.exp(i * DT * 5), 0.0, 0.0)) is None


quat = st.tuples(*[st.floats(-1.0, 1.0) for _ in range(4)]).filter(
    lambda q: 0.2 < math.sqrt(sum(x * x for x in q)))
rates = st.tuples(*[st.floats(-5.0, 5.0) for _ in range(3)])


@given(quat, rates)
def test_tilt_rate_is_the_derivative_of_the_tilt(q, omega) -> None:
    """d/dt acos(R_33) along R_dot = R S(omega), by a central difference."""
    r = rotation_from_q_wxyz(q)
    tilt = tilt_rad(r)
    if not 0.05 < tilt < math.pi - 0.05:
        return  # the derivative of acos is singular at 0 and pi
    h = 1e-6

    def moved(sign: float):
        # q_dot = 0.5 q (x) (0, omega): a small body rotation
        w, x, y, z = q
        p_, q_, r_ = (sign * h * c / 2.0 for c in omega)
        return rotation_from_q_wxyz((w - x * p_ - y * q_ - z * r_, w * p_ + x + y * r_ - z * q_,
                                     w * q_ - x * r_ + y + z * p_, w * r_ + x * q_ - y * p_ + z))
    numeric = (tilt_rad(moved(1.0)) - tilt_rad(moved(-1.0))) / (2 * h)
    assert tilt_rate_rad_s(r, omega) == pytest.approx(numeric, abs=1e-4)


def test_level_tilt_rate_is_the_horizontal_rate() -> None:
    assert tilt_rate_rad_s(LEVEL, (3.0, 4.0, 9.0)) == pytest.approx(5.0)


# ------------------------------------------------------------------ handover
def mode(name: str) -> ev.ModeChanged:
    return ev.ModeChanged("OFFBOARD", name, 4, 3 if name == "AUTO.LOITER" else 6)


def ack(accepted: bool) -> ev.CommandAck:
    return ev.CommandAck(176, "MAV_CMD_DO_SET_MODE", 0 if accepted else 4,
                         "MAV_RESULT_ACCEPTED" if accepted else "MAV_RESULT_FAILED",
                         accepted, 1, 1.0)


@pytest.mark.parametrize("said_by", [ack(True), mode("AUTO.LOITER")])
def test_handover_holds_on_the_ack_or_the_heartbeat_whichever_first(said_by) -> None:
    h = Handover(2.0, 2.0)
    assert h.start(10.0) == [CommandAction("hold")]
    assert h.feed(ev.LocalPosition(10010, ZERO, ZERO), 10.01) == ([], None)
    assert h.feed(said_by, 10.5) == ([], "the autopilot holds (AUTO.LOITER)")


@pytest.mark.parametrize("refusal", [
    ack(False), ev.CommandTimeout(176, "MAV_CMD_DO_SET_MODE", 5, 1.0), "timeout"])
def test_refused_hold_lands(refusal) -> None:
    h = Handover(2.0, 2.0)
    h.start(10.0)
    if refusal == "timeout":
        out, end = h.feed(ev.LocalPosition(12010, ZERO, ZERO), 12.01)
    else:
        out, end = h.feed(refusal, 10.1)
    assert end is None and out[-1] == CommandAction("land")
    assert isinstance(out[0], NoteAction) and "AUTO.LAND" in out[0].text
    assert h.feed(mode("AUTO.LAND"), 12.5) == ([], "the autopilot lands (AUTO.LAND)")


def test_after_the_take_over_it_watches_then_ends() -> None:
    h = Handover(2.0, 2.0, watch_s=0.3)
    h.start(10.0)
    assert h.feed(ack(True), 10.05) == ([], None)
    assert h.feed(ev.LocalPosition(10300, ZERO, ZERO), 10.3) == ([], None)
    assert h.feed(mode("AUTO.LAND"), 10.32) == ([], None)  # PX4's own decisions: not ours
    assert h.feed(ev.LocalPosition(10360, ZERO, ZERO), 10.36) == (
        [], "the autopilot holds (AUTO.LOITER)")


def test_refused_land_too_leaves_the_vehicle_to_the_autopilot() -> None:
    h = Handover(2.0, 2.0)
    h.start(10.0)
    h.feed(ack(False), 10.1)
    out, end = h.feed(ack(False), 10.2)
    assert out == [] and end is not None and "AUTO.LAND refused too" in end


# ------------------------------------------------------------------ closed loop
def rolled_vehicle(cmd_of_t, roll0_deg: float, delay_s: float, tau_s: float,
                   cfg: SafetyConfig = CFG, t_end_s: float = 1.5) -> tuple[float, object]:
    """Roll axis of a vehicle whose rate follows the command after a pure delay and a lag.

    1 ms physics, 100 Hz supervisor; the command is ``cmd_of_t(t)`` (clamped at 3.5 rad/s, as
    PX4 does) until the supervisor trips, zero afterwards.  Returns (largest roll, the trip).
    """
    h = 0.001
    phi, w = math.radians(roll0_deg), 0.0
    sent: list[tuple[float, float]] = []  # (t, command) as transmitted
    sup = Supervisor(cfg)
    trip = None
    worst = abs(phi)
    for k in range(int(t_end_s / h)):
        t = k * h
        if k % 10 == 0:
            c = 0.0 if trip is not None else max(-LIM, min(LIM, cmd_of_t(t)))
            if trip is None:
                trip = sup.check(t, roll(math.degrees(phi)), (w, 0.0, 0.0), (c, 0.0, 0.0), LIM,
                                 (0.01, 0.0, 0.0))
                if trip is not None:
                    c = 0.0  # the safe setpoint replaces this step's command
            sent.append((t, c))
        applied = 0.0  # the command sent delay_s ago
        for ts, cs in sent:
            if ts <= t - delay_s + 1e-12:
                applied = cs
        w += (applied - w) * h / tau_s
        phi += w * h
        worst = max(worst, abs(phi))
    return math.degrees(worst), trip


@pytest.mark.parametrize("roll0_deg", [0.0, 15.0, 30.0, 38.0])
@pytest.mark.parametrize("delay_s,tau_s", [(0.05, 0.1), (0.048, 0.06), (0.02, 0.02)])
def test_full_rate_command_never_takes_the_vehicle_past_45_deg(roll0_deg: float, delay_s: float,
                                                               tau_s: float) -> None:
    """3.5 rad/s further, with up to 150 ms of delay + lag: stopped short of 45 deg."""
    worst, trip = rolled_vehicle(lambda t: LIM, roll0_deg, delay_s, tau_s)
    assert trip is not None and trip.reason in ("tilt_predicted", "tilt")
    assert worst <= 45.0


def test_without_the_supervisor_the_same_command_passes_45_deg() -> None:
    off = SafetyConfig(max_tilt_deg=1e9, predicted_tilt_deg=1e9, saturation_fraction=2.0)
    worst, trip = rolled_vehicle(lambda t: LIM, 0.0, 0.05, 0.1, cfg=off)
    assert trip is None and worst > 45.0


def test_an_oscillating_command_is_stopped_short_of_45_deg() -> None:
    """A growing 3 Hz roll oscillation (a loop gone unstable) at 150 ms of delay + lag."""
    worst, trip = rolled_vehicle(lambda t: 4.0 * math.exp(t) * math.sin(2 * math.pi * 3 * t),
                                 0.0, 0.05, 0.1, t_end_s=3.0)
    assert trip is not None and worst <= 45.0


def test_a_transient_from_rest_is_no_divergence() -> None:
    """0.01 m, then 0.04 m, then 0.52 m (a lift-off transient): growing, but from rest."""
    def e(i: int):
        t = i * DT
        return (0.01 if t < 0.5 else 0.04 if t < 1.0 else 0.52, 0.0, 0.0)
    assert fly(Supervisor(CFG), 150, e_p=e) is None


# ------------------------------------------------------------------ config
def test_safety_section_is_optional_validated_and_refuses_unknown_keys(tmp_path) -> None:
    from pathlib import Path

    from companion.config import ConfigError, load_config

    base = Path(__file__).resolve().parents[1] / "configs" / "paper_case2.toml"
    assert load_config(base).safety == SafetyConfig()  # no [safety]: the defaults
    for bad, msg in (("max_tilt_deg = -1.0", "must be > 0"), ("tilt = 3.0", "unknown key"),
                     ("lookahead_s = \"long\"", "expected a number")):
        f = tmp_path / "bad.toml"
        f.write_text(f'extends = "{base}"\n[safety]\n{bad}\n')
        with pytest.raises(ConfigError, match=msg):
            load_config(f)


def test_bridged_steps_take_the_acceleration_over_the_samples_interval() -> None:
    """20 Hz samples, steps every 10 ms (the predictor's bridge): roll rate 0 then 1 rad/s one
    sample later is 20 rad/s^2 over its 50 ms, not 100 rad/s^2 over a step.  At 25 deg that is
    25 + 9.2 (1 rad/s x 0.16 s) + 5.7 (20 x 0.1 s x 0.05 s) = 39.9 deg: no trip; read per step,
    28.6 deg of it would be "in the pipe" and trip at 62.8 deg."""
    def omega(i: int):
        return (1.0 if i >= 5 else 0.0, 0.0, 0.0)

    def run(stamped: bool):
        sup = Supervisor(CFG)
        for i in range(10):
            stamp = 0.05 * (i // 5) if stamped else None
            trip = sup.check(i * DT, roll(25.0), omega(i), omega(i), LIM, (0.01, 0.0, 0.0),
                             stamp)
            if trip is not None:
                return trip
        return None

    assert run(stamped=True) is None
    trip = run(stamped=False)  # every step taken as a new sample: the old reading
    assert trip is not None and trip.reason == "tilt_predicted" and trip.value > 60.0
