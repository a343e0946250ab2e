"""The identification flight, sans-I/O: the schedule, the hover law, and IdentifyCore flying the
mock's vehicle model in process (no sockets): climb, hover, excitations on top, land."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion.config import load_config
from companion.flight import CommandAction, FinishedAction, SetpointAction, StepAction
from companion.identify.hover import HoverGains, HoverState, hover_step
from companion.identify.mission import (
    ExcitationPlan,
    IdentifyCore,
    identification_config,
    identification_options,
)
from companion.link import events as ev
from sitl_mock import vehicle as vm
from sitl_mock.config import default_config
from sitl_mock.dynamics import PlantParams
from tests.identify.conftest import ROOT

LEVEL = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


# ---------------------------------------------------------------- the schedule
def test_every_rate_pulse_ends_level_with_no_net_velocity() -> None:
    plan = ExcitationPlan()
    dt = 0.0001
    for p in plan.pulses():
        t = np.arange(p.start_s, p.end_s, dt) + dt / 2  # midpoints: exact for the steps
        angle = np.cumsum([p.value(x) for x in t]) * dt  # attitude excursion
        assert abs(angle[-1]) < 1e-9  # back level
        assert abs(np.sum(angle) * dt) < 1e-3 * p.amplitude * p.half_s ** 2  # no net tilt
        assert np.abs(angle).max() == pytest.approx(p.amplitude * p.half_s, rel=1e-3)


def test_schedule_excites_one_axis_at_a_time_after_settling() -> None:
    plan = ExcitationPlan(repeats=1)
    ps = plan.pulses()
    assert [p.axis for p in ps] == ["roll", "roll", "pitch", "pitch", "yaw", "yaw",
                                   "thrust", "thrust"]
    assert ps[0].start_s == plan.settle_s
    assert all(b.start_s >= a.end_s + plan.gap_s - 1e-12 for a, b in zip(ps, ps[1:]))
    assert plan.value(0.5 * plan.settle_s) == ((0.0, 0.0, 0.0), 0.0)
    assert plan.value(ps[-1].start_s + 1e-6) == ((0.0, 0.0, 0.0), plan.thrust_fraction)


@pytest.mark.parametrize("kwargs", [{"repeats": 0}, {"thrust_fraction": 0.6},
                                    {"rate_amplitude_rad_s": float("nan")},
                                    {"rate_half_s": (0.1, 0.0)}])
def test_a_plan_that_is_not_small_or_not_a_plan_is_refused(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        ExcitationPlan(**kwargs)


# ---------------------------------------------------------------- the hover law
def test_hover_law_at_the_reference_asks_for_nothing_but_the_weight() -> None:
    s, w, thrust = hover_step(HoverGains(), HoverState(), 0.45, 9.81, (0.0, 0.0, -2.0),
                              (0.0, 0.0, 0.0), LEVEL, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0, 0.01)
    assert w == pytest.approx((0.0, 0.0, 0.0)) and thrust == pytest.approx(0.45 * 9.81)


def test_hover_law_rolls_left_towards_a_reference_to_the_west() -> None:
    """East of the reference: accelerate west, i.e. roll left (negative FRD roll rate)."""
    _, w, _ = hover_step(HoverGains(), HoverState(), 0.45, 9.81, (0.0, 1.0, -2.0),
                         (0.0, 0.0, 0.0), LEVEL, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0, 0.01)
    assert w[0] < 0.0 and abs(w[1]) < 1e-9
    _, w, _ = hover_step(HoverGains(), HoverState(), 0.45, 9.81, (1.0, 0.0, -2.0),
                         (0.0, 0.0, 0.0), LEVEL, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0, 0.01)
    assert w[1] > 0.0  # north of it: pitch up (nose up tilts the thrust backwards)


def test_hover_law_bounds_tilt_and_rates_far_from_the_reference() -> None:
    g = HoverGains()
    _, w, thrust = hover_step(g, HoverState(), 0.45, 9.81, (50.0, -40.0, 5.0), (3.0, 0.0, 2.0),
                              LEVEL, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0, 0.01)
    assert max(abs(x) for x in w) <= g.rate_max_rad_s and 0.0 < thrust < 3 * 0.45 * 9.81


# ---------------------------------------------------------------- a whole flight in process
def _quat(r: tuple[float, ...]) -> tuple[float, float, float, float]:
    w = math.sqrt(max(1.0 + r[0] + r[4] + r[8], 1e-12)) / 2.0
    return (w, (r[7] - r[5]) / (4 * w), (r[2] - r[6]) / (4 * w), (r[3] - r[1]) / (4 * w))


@pytest.mark.parametrize(("delay_s", "tau_s"), [(0.0, 0.02), (0.05, 0.08)])
def test_identification_flight_climbs_excites_and_lands(delay_s: float, tau_s: float) -> None:
    """The mock's vehicle model (true mass 0.53 kg, thrust 10.4 N at 1) with a rate delay and
    lag, state at 100 Hz: the core takes off, holds, runs the schedule and asks to land; what
    it sends is the hover law's command plus the schedule, finite and in range."""
    cfg = identification_config(load_config(ROOT / "configs" / "identify_mock.toml"))
    plan = ExcitationPlan(repeats=1)
    core = IdentifyCore(cfg, identification_options(plan), plan)
    vcfg = dataclasses.replace(default_config().vehicle, rate_delay_s=delay_s, rate_tau_s=tau_s)
    params = PlantParams(mass_kg=0.53, disturbance=False)
    state = vm.initial_vehicle_state()
    rng = np.random.default_rng(0)
    cmd = ((0.0, 0.0, 0.0), 0.0)
    actions: list[object] = []

    def feed(event: object) -> None:
        nonlocal cmd
        for a in core.feed(event):
            actions.append(a)
            if isinstance(a, SetpointAction):
                cmd = (a.omega_frd_rad_s, a.thrust_norm)
            elif a == CommandAction("offboard"):
                feed(ev.ModeChanged("AUTO.LOITER", "OFFBOARD", 6, 0))
            elif a == CommandAction("arm"):
                feed(ev.ArmedChanged(True))

    feed(ev.AutopilotConnected(1, 1))
    max_tilt = 0.0
    for k in range(int((plan.duration_s + 40.0) * 1000)):
        state = vm.step(vcfg, params, state, cmd[1], cmd[0], 0.001, rng)
        if k % 10 == 0:
            pl = state.plant
            t_ms = int(round(pl.t_s * 1000)) + 1000
            feed(ev.AttitudeQuaternion(t_ms, _quat(pl.r_body_to_ned), state.omega_frd_rad_s))
            feed(ev.LocalPosition(t_ms, pl.p_ned_m, pl.v_ned_m_s))
            if core.phase == "flying":
                max_tilt = max(max_tilt, math.degrees(math.acos(min(1.0, pl.r_body_to_ned[8]))))
        if core.phase == "landing":
            break
    assert core.excitations_done and core.excitations_aborted is None
    assert CommandAction("land") in actions
    assert max_tilt < 15.0
    assert abs(state.plant.p_ned_m[2] + cfg.flight.takeoff_altitude_m) < 0.5
    sp = [a for a in actions if isinstance(a, SetpointAction) and a.cause == "periodic"]
    steps = [a for a in actions if isinstance(a, StepAction)]
    assert len(sp) == len(steps) > 1000  # one setpoint per control step
    t_hover = core._t_hover_s
    assert t_hover is not None
    lim = cfg.limits.rate_max_rad_s
    for a, s in zip(sp, steps):
        dw, frac = plan.value(a.t_s - t_hover) if a.t_s >= t_hover else ((0.0, 0.0, 0.0), 0.0)
        law = s.signals["omega_frd_rad_s"]
        assert a.omega_frd_rad_s == pytest.approx(
            tuple(min(max(law[i] + dw[i], -lim), lim) for i in range(3)), abs=1e-9)
        thrust_n = s.signals["thrust_n"] + frac * cfg.vehicle.nominal_mass_kg * 9.81
        assert a.thrust_norm == pytest.approx(min(max(thrust_n / cfg.vehicle.thrust_max_n, 0), 1))
    assert core.steps_excited > 0.5 * sum(4 * p.half_s for p in plan.pulses()) * 100
    out = core.feed(ev.ModeChanged("OFFBOARD", "AUTO.LAND", 4, 6)) + \
        core.feed(ev.ArmedChanged(False))
    assert out[-1] == FinishedAction(True, "landed and disarmed")
