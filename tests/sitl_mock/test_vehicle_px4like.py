"""The PX4 SIH-like vehicle: rate-command delay, thrust lag, linear drag, motor limits."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sitl_mock import dynamics
from sitl_mock.config import VehicleConfig
from sitl_mock.dynamics import PlantParams
from sitl_mock.vehicle import VehicleState, initial_vehicle_state, step

DT = 0.001
PARAMS = PlantParams(mass_kg=1.0)  # SIH_MASS, no disturbance
HOVER = 9.81 / 20.0  # normalized hover thrust of 1 kg on 20 N
AIR = VehicleConfig(thrust_max_n=20.0, rate_tau_s=0.0, ground_contact=False)


def airborne() -> VehicleState:
    """In the air at 10 m, level, at rest, hovering thrust already reached."""
    s = initial_vehicle_state()
    return s._replace(plant=s.plant._replace(p_ned_m=(0.0, 0.0, -10.0)), on_ground=False,
                      thrust_n=HOVER * 20.0)


def run(vcfg: VehicleConfig, s: VehicleState, seconds: float, thrust: float, omega=(0.0, 0.0, 0.0),
        record=None) -> VehicleState:
    rng = np.random.default_rng(0)
    for _ in range(round(seconds / DT)):
        s = step(vcfg, PARAMS, s, thrust, omega, DT, rng)
        if record is not None:
            record.append(s)
    return s


# ------------------------------------------------------------------ rate_delay_s
@pytest.mark.parametrize("delay_s", [0.001, 0.03, 0.048])
def test_a_rate_step_reaches_the_rate_loop_exactly_rate_delay_s_later(delay_s: float) -> None:
    vcfg = dataclasses.replace(AIR, rate_delay_s=delay_s)
    s = run(vcfg, airborne(), 0.1, HOVER)  # zero rates until t = 0.1 s
    t_cmd = s.plant.t_s
    trace: list[VehicleState] = []
    run(vcfg, s, 0.1, HOVER, (0.0, 0.5, 0.0), trace)
    # with rate_tau_s = 0 the rate reached is the command in effect: the step's start time
    starts = [t_cmd + k * DT for k in range(len(trace))]
    first = next(t for t, st in zip(starts, trace, strict=True) if st.omega_frd_rad_s[1] != 0.0)
    assert first == pytest.approx(t_cmd + delay_s, abs=1e-9)
    assert all(st.rate_cmd_frd_rad_s == (0.0, 0.5, 0.0)
               for t, st in zip(starts, trace, strict=True) if t >= t_cmd + delay_s - 1e-9)


def test_without_delay_the_command_acts_in_the_same_step() -> None:
    s = run(AIR, airborne(), 0.001, HOVER, (0.3, 0.0, 0.0))
    assert s.omega_frd_rad_s == (0.3, 0.0, 0.0) and s.rate_queue == ()


def test_the_delay_line_keeps_every_change_in_order() -> None:
    """A command that changes faster than the delay still comes out whole, late by the delay."""
    vcfg = dataclasses.replace(AIR, rate_delay_s=0.02)
    s = airborne()
    rng = np.random.default_rng(0)
    commanded, reached = [], []
    for k in range(200):
        cmd = (0.0, 0.1 * ((k // 5) % 4), 0.0)  # a new value every 5 ms
        commanded.append(cmd)
        s = step(vcfg, PARAMS, s, HOVER, cmd, DT, rng)
        reached.append(s.omega_frd_rad_s)
    assert reached[20:] == commanded[:-20]
    assert all(r == (0.0, 0.0, 0.0) for r in reached[:20])


def test_delay_and_lag_compose() -> None:
    """delay, then the first-order lag: 63 % of a step after delay + tau."""
    vcfg = dataclasses.replace(AIR, rate_delay_s=0.03, rate_tau_s=0.05)
    trace: list[VehicleState] = []
    run(vcfg, airborne(), 0.2, HOVER, (1.0, 0.0, 0.0), trace)
    assert trace[29].omega_frd_rad_s[0] == 0.0  # the step starting at t = 0.029
    assert trace[30 + 50 - 1].omega_frd_rad_s[0] == pytest.approx(1 - math.exp(-1), abs=0.01)


# ------------------------------------------------------------------ thrust_tau_s
def test_thrust_follows_a_first_order_lag() -> None:
    vcfg = dataclasses.replace(AIR, thrust_tau_s=0.05)
    s = airborne()._replace(thrust_n=0.0)
    trace: list[VehicleState] = []
    run(vcfg, s, 0.2, 0.5, record=trace)
    for t_s in (0.01, 0.05, 0.1, 0.2):
        k = round(t_s / DT) - 1
        assert trace[k].thrust_n == pytest.approx(10.0 * (1 - math.exp(-t_s / 0.05)), rel=1e-6)


def test_without_thrust_lag_thrust_is_immediate() -> None:
    s = run(AIR, airborne()._replace(thrust_n=0.0), 0.001, 0.5)
    assert s.thrust_n == 10.0


# ------------------------------------------------------------------ drag_n_per_m_s
def test_linear_drag_slows_a_level_hovering_vehicle_exponentially() -> None:
    params = dataclasses.replace(PARAMS, drag_n_per_m_s=1.0)  # SIH_KDV = 1 N/(m/s), 1 kg
    s = airborne()
    s = s._replace(plant=s.plant._replace(v_ned_m_s=(2.0, -1.0, 0.0)))
    rng = np.random.default_rng(0)
    for _ in range(1000):
        s = step(AIR, params, s, HOVER, (0.0, 0.0, 0.0), DT, rng)
    v = s.plant.v_ned_m_s
    assert v[0] == pytest.approx(2.0 * math.exp(-1.0), rel=1e-3)
    assert v[1] == pytest.approx(-1.0 * math.exp(-1.0), rel=1e-3)


def test_drag_is_in_the_acceleration_of_1b() -> None:
    params = dataclasses.replace(PARAMS, drag_n_per_m_s=0.5)
    st = dynamics.initial_state(v_ned_m_s=(1.0, 2.0, -3.0))
    a = dynamics.acceleration(params, st, 0.0)
    assert a == pytest.approx((-0.5, -1.0, 9.81 + 1.5))


def test_negative_drag_is_refused() -> None:
    with pytest.raises(ValueError, match="drag_n_per_m_s"):
        PlantParams(drag_n_per_m_s=-1.0)


# ------------------------------------------------------------------ motor limits
MOTORS = dataclasses.replace(AIR, rate_tau_s=0.05, roll_pitch_accel_rad_s2=160.0,
                             yaw_accel_rad_s2=13.3)


def test_without_thrust_the_motors_cannot_change_the_rates() -> None:
    s = airborne()._replace(thrust_n=0.0, omega_frd_rad_s=(1.0, -0.5, 0.2))
    s = run(MOTORS, s, 0.1, 0.0, (0.0, 0.0, 0.0))
    assert s.omega_frd_rad_s == pytest.approx((1.0, -0.5, 0.2))


def test_at_hover_the_angular_acceleration_is_bounded_by_the_motors() -> None:
    """Roll and pitch steps together ask 2 x 69 rad/s^2 of the first-order loop; motors at
    thrust +- (|a_roll| + |a_pitch|) >= 0 grant 160 x hover thrust = 78 rad/s^2 in all."""
    trace: list[VehicleState] = []
    run(MOTORS, airborne(), 0.02, HOVER, (3.5, 3.5, 0.0), trace)
    rp = np.array([st.omega_frd_rad_s[:2] for st in trace])
    accel = np.abs(np.diff(np.vstack([[0.0, 0.0], rp]), axis=0)).sum(axis=1) / DT
    assert max(accel) <= 160.0 * HOVER + 1e-6
    assert max(accel) >= 0.99 * 160.0 * HOVER  # and the rate loop uses all of it
    unlimited: list[VehicleState] = []
    run(dataclasses.replace(MOTORS, roll_pitch_accel_rad_s2=0.0), airborne(), 0.02, HOVER,
        (3.5, 3.5, 0.0), unlimited)
    assert unlimited[0].omega_frd_rad_s[0] > rp[0, 0]


def test_a_small_rate_step_at_hover_is_the_plain_first_order_lag() -> None:
    limited: list[VehicleState] = []
    plain: list[VehicleState] = []
    run(MOTORS, airborne(), 0.1, HOVER, (0.0, 0.3, 0.0), limited)
    run(dataclasses.replace(MOTORS, roll_pitch_accel_rad_s2=0.0, yaw_accel_rad_s2=0.0),
        airborne(), 0.1, HOVER, (0.0, 0.3, 0.0), plain)
    assert [s.omega_frd_rad_s for s in limited] == [s.omega_frd_rad_s for s in plain]


def test_near_full_thrust_torque_takes_thrust_away() -> None:
    s = airborne()._replace(thrust_n=19.0)
    s = step(MOTORS, PARAMS, s, 0.95, (3.5, 3.5, 0.0), DT, np.random.default_rng(0))
    assert s.thrust_n < 19.0  # lowered to make room for roll and pitch (MC_AIRMODE = 0)
    assert s.omega_frd_rad_s[0] > 0.0


def test_yaw_gets_only_what_roll_and_pitch_leave() -> None:
    s = airborne()
    yaw_only = step(MOTORS, PARAMS, s, HOVER, (0.0, 0.0, 1.0), DT, np.random.default_rng(0))
    assert yaw_only.omega_frd_rad_s[2] == pytest.approx(13.3 * HOVER * DT)
    both = step(MOTORS, PARAMS, s, HOVER, (3.5, 3.5, 1.0), DT, np.random.default_rng(0))
    assert both.omega_frd_rad_s[2] == pytest.approx(0.0, abs=1e-12)  # roll, pitch took it all
