"""The flight core, sans-I/O: literal session events in, actions out (no sockets, no clock)."""

from __future__ import annotations

import itertools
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
    StepAction,
    StopRequest,
    decode_input,
    encode_input,
    rerun,
)
from companion.flight.approach import ApproachParams, approach_step, start_approach
from companion.flight.reference import ReferenceTracker
from companion.link import events as ev

ROOT = Path(__file__).resolve().parents[1]
CFG = load_config(ROOT / "configs" / "mock_case2.toml")
Q_LEVEL = (1.0, 0.0, 0.0, 0.0)


def target_at(t_s: float) -> ev.TargetReport:
    """The mock's target, reference (40), as a FOLLOW_TARGET already in local NED."""
    p = (math.sin(t_s), math.cos(t_s), -(2.0 + 0.5 * math.sin(t_s)))
    return ev.TargetReport(2, "FOLLOW_TARGET", t_s, "sender", t_s, p)


class Script:
    """Drives a core with an autopilot that streams state every 10 ms; records everything."""

    def __init__(self, options: FlightOptions | None = None, cfg=CFG) -> None:
        # the scripted vehicle never moves, so its commanded body rates saturate for good and the
        # safety supervisor rightly trips on it (tests/test_supervisor*.py): off for the phases
        from companion.config import replace_section

        cfg = replace_section(cfg, "safety", saturation_fraction=2.0)
        self.core = FlightCore(cfg, options or FlightOptions(duration_s=1.0, settle_s=0.2))
        self.t_ms = 1000
        self.inputs: list[object] = []
        self.actions: list[object] = []
        self.p_ned_m = (0.0, 0.0, 0.0)

    def feed(self, event: object) -> list[object]:
        self.inputs.append(event)
        out = self.core.feed(event)
        self.actions += out
        return out

    def sample(self, dt_ms: int = 10, target: bool = True) -> list[object]:
        """One state sample (attitude then position) and, every 50 ms, a target report."""
        self.t_ms += dt_ms
        if self.core.sub_phase == "spoolup":  # the thrust ramp lifts it off (takeoff.py)
            self.p_ned_m = (0.0, 0.0, -0.1)
        out = self.feed(ev.AttitudeQuaternion(self.t_ms, Q_LEVEL, (0.0, 0.0, 0.0)))
        if target and self.t_ms % 50 == 0:
            out += self.feed(target_at(self.t_ms / 1000.0))
        out += self.feed(ev.LocalPosition(self.t_ms, self.p_ned_m, (0.0, 0.0, 0.0)))
        return out

    def until(self, predicate, max_samples: int = 20000) -> list[object]:
        out: list[object] = []
        for _ in range(max_samples):
            new = self.sample()
            out += new
            if any(predicate(a) for a in new):
                return out
        raise AssertionError("condition never met")

    def to_flying(self) -> None:
        self.feed(ev.AutopilotConnected(1, 1))
        self.until(lambda a: a == CommandAction("offboard"))
        self.feed(ev.ModeChanged("AUTO.LOITER", "OFFBOARD", 6, 0))
        self.feed(ev.ArmedChanged(True))

    def setpoints(self) -> list[SetpointAction]:
        return [a for a in self.actions if isinstance(a, SetpointAction)]


def test_nothing_happens_before_the_autopilot_is_heard() -> None:
    s = Script()
    assert s.sample() == [] and s.sample() == []
    assert s.core.phase == "connect"


def test_entry_streams_then_offboard_then_arm_then_initial_setpoint() -> None:
    s = Script()
    s.feed(ev.AutopilotConnected(1, 1))
    out = s.until(lambda a: a == CommandAction("offboard"))
    entry = [a for a in out if isinstance(a, SetpointAction)]
    assert entry and all(a.cause == "entry" and a.thrust_norm == 0.0 for a in entry)
    assert entry[-1].t_s - entry[0].t_s >= CFG.flight.entry_stream_s - 0.06
    # PX4 needs > 2 Hz; ours stream at 1 / entry_period_s
    gaps = [b.t_s - a.t_s for a, b in itertools.pairwise(entry)]
    assert max(gaps) <= 0.1
    assert s.feed(ev.ModeChanged("AUTO.LOITER", "OFFBOARD", 6, 0))[-1] == CommandAction("arm")
    pending = [a for _ in range(5) for a in s.sample() if isinstance(a, SetpointAction)]
    assert pending and {a.cause for a in pending} == {"entry"}  # streaming while arm is pending
    s.feed(ev.ArmedChanged(True))
    first = [a for a in s.sample() if isinstance(a, SetpointAction)]
    assert [a.cause for a in first] == ["spoolup"]  # level rates, thrust ramp (takeoff.py)
    assert first[0].omega_frd_rad_s == (0.0, 0.0, 0.0) and 0.0 < first[0].thrust_norm < 1.0


def test_rejected_offboard_is_reported_by_name_retried_then_given_up() -> None:
    s = Script(FlightOptions(duration_s=1.0, attempts=2, retry_s=0.2))
    s.feed(ev.AutopilotConnected(1, 1))
    s.until(lambda a: a == CommandAction("offboard"))
    nack = ev.CommandAck(176, "MAV_CMD_DO_SET_MODE", 1, "MAV_RESULT_TEMPORARILY_REJECTED", False, 1)
    notes = s.feed(nack)
    assert any(isinstance(n, NoteAction) and "MAV_RESULT_TEMPORARILY_REJECTED" in n.text for n in notes)
    s.until(lambda a: a == CommandAction("offboard"))  # the retry, 0.2 s later
    out = s.feed(nack)
    assert isinstance(out[-1], FinishedAction) and not out[-1].ok
    assert "failed after 2 tries" in out[-1].reason and s.core.phase == "done"


def test_rejected_arm_names_the_result() -> None:
    s = Script(FlightOptions(duration_s=1.0, attempts=1))
    s.feed(ev.AutopilotConnected(1, 1))
    s.until(lambda a: a == CommandAction("offboard"))
    s.feed(ev.ModeChanged("AUTO.LOITER", "OFFBOARD", 6, 0))
    out = s.feed(ev.CommandAck(400, "MAV_CMD_COMPONENT_ARM_DISARM", 4, "MAV_RESULT_FAILED", False, 1))
    assert "MAV_RESULT_FAILED" in out[0].text
    assert isinstance(out[-1], FinishedAction) and not out[-1].ok


@pytest.mark.parametrize(("gap_ms", "dt_s"), [(10, 0.01), (100, 0.02), (1, 0.001)])
def test_control_dt_comes_from_time_boot_ms_clamped(gap_ms: int, dt_s: float) -> None:
    s = Script()
    s.to_flying()
    s.sample()
    s.sample()
    steps = [a for a in s.sample(gap_ms) if isinstance(a, StepAction)]
    expected = min(max(dt_s, CFG.flight.dt_min_s), CFG.flight.dt_max_s)
    assert steps[-1].signals["dt_s"] == pytest.approx(expected)


def test_full_flight_climbs_approaches_tracks_and_lands_on_disarm() -> None:
    s = Script(FlightOptions(duration_s=1.0, settle_s=0.2))
    s.to_flying()
    s.until(lambda a: a == CommandAction("land"))
    phases = [a.text for a in s.actions if isinstance(a, NoteAction) and a.kind == "phase"]
    assert any("take-off altitude reached" in p for p in phases)
    assert any("tracking the target" in p for p in phases)
    n_sent = len(s.setpoints())
    s.feed(ev.ModeChanged("OFFBOARD", "AUTO.LAND", 4, 6))
    s.sample()
    assert len(s.setpoints()) == n_sent  # nothing is sent while AUTO.LAND flies
    out = s.feed(ev.ArmedChanged(False))
    assert out[-1] == FinishedAction(True, "landed and disarmed")
    summary = s.core.summary()
    assert summary["landed"] and summary["offboard_failsafes"] == 0
    assert summary["rmse_ep_m"] is not None and summary["setpoints_sent"] == n_sent


def test_reference_never_jumps_from_take_off_to_tracking() -> None:
    s = Script(FlightOptions(duration_s=0.5, settle_s=0.1))
    s.to_flying()
    s.until(lambda a: a == CommandAction("land"))
    p_d = [a.signals["p_d_ned_m"] for a in s.actions
           if isinstance(a, StepAction) and a.signals["phase"] != "spoolup"]
    assert p_d[0] == pytest.approx((0.0, 0.0, -0.1))  # starts where the vehicle lifted off
    steps = [math.dist(a, b) for a, b in itertools.pairwise(p_d)]
    # at most (approach speed + target speed ~1.1 m/s) x 10 ms, plus the 3 mm handover
    assert max(steps) < (CFG.flight.approach_speed_m_s + 1.2) * 0.01 + 0.004


def test_no_setpoint_is_ever_non_finite_or_out_of_range() -> None:
    s = Script(FlightOptions(duration_s=0.5, settle_s=0.1))
    s.to_flying()
    s.p_ned_m = (50.0, -30.0, 5.0)  # absurdly far: everything saturates
    for _ in range(300):
        s.sample()
    sp = s.setpoints()
    assert sp
    for a in sp:
        assert all(math.isfinite(w) and abs(w) <= CFG.limits.rate_max_rad_s for w in a.omega_frd_rad_s)
        assert math.isfinite(a.thrust_norm) and 0.0 <= a.thrust_norm <= 1.0


def test_keepalive_holds_within_max_silence_of_autopilot_time() -> None:
    s = Script(FlightOptions(duration_s=3.0, settle_s=0.1))
    s.to_flying()
    s.until(lambda a: a == CommandAction("land"))
    t = [a.t_s for a in s.setpoints()]
    assert max(b - a for a, b in itertools.pairwise(t)) <= CFG.trigger.max_silence_s + 0.011


def test_reboot_stops_setpoints_and_commands_nothing() -> None:
    s = Script()
    s.to_flying()
    for _ in range(20):
        s.sample()
    out = s.feed(ev.AutopilotRebooted(1200, 50))
    assert isinstance(out[-1], FinishedAction) and "rebooted" in out[-1].reason
    s.t_ms = 60
    after = s.sample() + s.feed(ev.ModeChanged(None, "AUTO.LOITER", 4, 3)) + s.sample()
    assert after == []  # no setpoint, no re-arm, no OFFBOARD


def test_leaving_offboard_uncommanded_counts_a_failsafe_and_stops() -> None:
    s = Script()
    s.to_flying()
    s.sample()
    out = s.feed(ev.ModeChanged("OFFBOARD", "AUTO.LOITER", 4, 3))
    assert s.core.offboard_failsafes == 1
    assert isinstance(out[-1], FinishedAction) and not out[-1].ok
    assert s.sample() == []


def test_stop_request_lands() -> None:
    s = Script()
    s.to_flying()
    s.sample()
    out = s.feed(StopRequest("interrupted"))
    assert out[-1] == CommandAction("land")
    assert s.core.phase == "landing"


def test_stop_before_take_off_ends_without_commands() -> None:
    s = Script()
    s.feed(ev.AutopilotConnected(1, 1))
    out = s.feed(StopRequest("interrupted"))
    assert isinstance(out[-1], FinishedAction) and not any(isinstance(a, CommandAction) for a in out)


def test_recorded_inputs_rerun_to_the_same_setpoints_bit_for_bit() -> None:
    s = Script(FlightOptions(duration_s=0.5, settle_s=0.1))
    s.to_flying()
    s.until(lambda a: a == CommandAction("land"))
    records = [encode_input(e) for e in s.inputs]
    assert all(decode_input(r) == e for r, e in zip(records, s.inputs))
    again = [a for _, a in rerun(s.core.cfg, s.core.opt, records)]
    assert again == s.setpoints()


def test_target_time_on_another_clock_is_mapped_by_its_least_delayed_offset() -> None:
    ref = ReferenceTracker(CFG, None, "follow-target")
    far = ev.TargetReport(2, "FOLLOW_TARGET", 5000.0, "sender", 0.0, (0.0, 0.0, 0.0))
    assert ref.map_time(far, 10.0) == pytest.approx(10.0)
    later = ev.TargetReport(2, "FOLLOW_TARGET", 5000.5, "sender", 0.0, (0.0, 0.0, 0.0))
    assert ref.map_time(later, 10.6) == pytest.approx(10.5)  # 0.1 s of delay is not time
    near = ev.TargetReport(2, "FOLLOW_TARGET", 10.0, "sender", 0.0, (0.0, 0.0, 0.0))
    assert ReferenceTracker(CFG, None, "follow-target").map_time(near, 10.02) == 10.0


def test_approach_reference_converges_exponentially_on_a_moving_goal() -> None:
    ap = ApproachParams(1.0)
    s = start_approach(0.0, (0.0, 0.0, 0.0))
    for k in range(1, 1001):  # 10 s towards a goal circling at 1 m/s
        t = k * 0.01
        s = approach_step(ap, s, t, (math.sin(t), math.cos(t), -2.0), (math.cos(t), -math.sin(t), 0.0))
    assert math.dist(s.p_ned_m, (math.sin(10.0), math.cos(10.0), -2.0)) < 1e-4


def test_approach_meets_the_paper_target_from_every_start_phase() -> None:
    """The target of (40) accelerates at 1.0-1.1 m/s^2; with the flight's 1.5 m/s^2 bound on the
    approach (px4_sitl.toml) the approach once settled into an orbit 1 m behind it in 8 of 64
    start phases and never handed over (seen on PX4 SITL).  Now every phase meets it in < 6 s."""
    ap = ApproachParams(1.0, accel_m_s2=1.5)

    def goal(t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        return ((math.sin(t), math.cos(t), -(2.0 + 0.5 * math.sin(t))),
                (math.cos(t), -math.sin(t), -0.5 * math.cos(t)))

    worst = 0.0
    for i in range(64):
        t0 = i * 2.0 * math.pi / 64
        s = start_approach(t0, (0.0, 0.0, -2.0))
        met = None
        for k in range(1, 7500):  # 60 s at PX4's 8 ms samples
            t = t0 + k * 0.008
            g, gv = goal(t)
            s = approach_step(ap, s, t, g, gv)
            if math.dist(s.p_ned_m, g) < 0.003 and math.dist(s.v_ned_m_s, gv) < 0.02:
                met = t - t0
                break
        assert met is not None, f"start phase {t0:.2f} rad: the approach never met the target"
        worst = max(worst, met)
    assert worst < 6.0


def test_approach_acceleration_lag_makes_the_reference_c2_and_still_meets_the_target() -> None:
    """With accel_tau_s the approach's acceleration moves continuously (bounded jerk): a kink of
    v_a was a step of alpha_dot, i.e. a spike of Omega_hat through filter (31)."""
    def goal(t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        return ((math.sin(t), math.cos(t), -(2.0 + 0.5 * math.sin(t))),
                (math.cos(t), -math.sin(t), -0.5 * math.cos(t)))

    def fly(tau: float) -> tuple[float, float | None]:
        ap = ApproachParams(1.0, accel_m_s2=1.0, accel_tau_s=tau)
        s = start_approach(3.0, (0.0, 0.0, -2.0))
        a_prev, v_prev, jerk, met = None, s.v_ned_m_s, 0.0, None
        for k in range(1, 5000):
            t = 3.0 + k * 0.008
            g, gv = goal(t)
            s = approach_step(ap, s, t, g, gv)
            a = [(s.v_ned_m_s[i] - v_prev[i]) / 0.008 for i in range(3)]
            if a_prev is not None:
                jerk = max(jerk, math.dist(a, a_prev) / 0.008)
            a_prev, v_prev = a, s.v_ned_m_s
            if met is None and math.dist(s.p_ned_m, g) < 0.003 and math.dist(s.v_ned_m_s, gv) < 0.02:
                met = t - 3.0
        return jerk, met

    jerk_off, met_off = fly(0.0)
    jerk_on, met_on = fly(0.2)
    assert jerk_off > 50.0  # m/s^3: the acceleration steps within one 8 ms step
    assert jerk_on < 20.0
    assert met_off is not None and met_on is not None and met_on < 10.0


def test_paper_observer_without_conditioning_flies_the_same_phases() -> None:
    from companion.config import replace_section

    raw = replace_section(CFG, "conditioning", kind="none", velocity_source="observer")
    s = Script(FlightOptions(duration_s=0.5, settle_s=0.1), cfg=raw)
    s.to_flying()
    s.until(lambda a: a == CommandAction("land"))
    steps = [a.signals for a in s.actions if isinstance(a, StepAction)]
    track = [g for g in steps if g["phase"] == "track"]
    assert track and track[-1]["p_d_ned_m"] == track[-1]["p_target_ned_m"]  # the raw held report


def test_backlog_skips_only_state_samples_older_than_50_ms_behind_the_newest() -> None:
    from companion.app import _stale_samples

    def pair(t_ms: int) -> list[object]:
        return [ev.AttitudeQuaternion(t_ms, Q_LEVEL, (0.0, 0.0, 0.0)),
                ev.LocalPosition(t_ms, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))]

    assert _stale_samples([]) == set() and _stale_samples(pair(10)) == set()
    assert _stale_samples(pair(10) + pair(20)) == set()  # a simulator's burst: all fed
    stale = _stale_samples(pair(10) + [target_at(0.01)] + pair(100))
    assert stale == {0, 1}  # 90 ms behind: skipped; the target report is kept


def test_autopilot_lost_in_flight_ends_the_run() -> None:
    s = Script()
    s.to_flying()
    out = s.feed(ev.AutopilotLost(3.2))
    assert isinstance(out[-1], FinishedAction) and "autopilot lost" in out[-1].reason


def test_px4_sitl_config_loads_and_flies_the_phases() -> None:
    cfg = load_config(ROOT / "configs" / "px4_sitl.toml")
    # the identified profile (px4_sih_profile.toml): m_o g / hover thrust, not SIH's 4 x 5 N
    assert 15.0 < cfg.vehicle.thrust_max_n < 19.0 and cfg.vehicle.nominal_mass_kg == pytest.approx(0.85)
    assert cfg.vehicle.rate_delay_s > 0.0 and cfg.predictor.kind == "smith"
    s = Script(FlightOptions(duration_s=0.5, settle_s=0.1), cfg=cfg)
    s.to_flying()
    s.until(lambda a: a == CommandAction("land"))
    hover = [a.thrust_norm for a in s.setpoints() if a.cause == "initial"]
    assert hover and 0.3 < hover[0] < 0.7  # about the hover thrust / 20 N at lift-off
