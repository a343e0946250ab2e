"""PX4's rate loop in the mock (rate_loop = "px4"): second order, PX4's gains, saturating."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sitl_mock import rateloop
from sitl_mock.autopilot import Autopilot
from sitl_mock.config import load_config
from sitl_mock.dynamics import PlantParams
from sitl_mock.modes import Mode
from sitl_mock.vehicle import VehicleState, initial_vehicle_state, step

from .helpers import Client
from .test_config import MOCK_TOML

PX4SIH = load_config(MOCK_TOML.parent / "mock_px4sih.toml")
VCFG = dataclasses.replace(PX4SIH.vehicle, ground_contact=False, rate_delay_s=0.0)
PARAMS = PlantParams(mass_kg=1.0, drag_n_per_m_s=1.0)
HOVER = 9.81 / 20.0


def airborne() -> VehicleState:
    s = initial_vehicle_state()
    return s._replace(plant=s.plant._replace(p_ned_m=(0.0, 0.0, -50.0)), on_ground=False,
                      thrust_n=HOVER * 20.0)


def response(omega_sp, seconds: float, thrust: float = HOVER, vcfg=VCFG) -> np.ndarray:
    s, rng, out = airborne(), np.random.default_rng(0), []
    for _ in range(round(seconds / 0.001)):
        s = step(vcfg, PARAMS, s, thrust, omega_sp, 0.001, rng)
        out.append(s.omega_frd_rad_s)
    return np.array(out)


def test_a_small_step_rises_like_a_damped_second_order_loop() -> None:
    """PX4's gains on SIH: P 0.15 x 0.707 x 160 rad/s^2 and a 50 ms motor lag make
    omega_n = sqrt(17 / 0.05) ~ 18 rad/s; the D term and SIH's damping keep it well damped."""
    w = response((0.2, 0.0, 0.0), 0.6)[:, 0]
    t63 = (np.argmax(w >= 0.63 * 0.2) + 1) * 0.001
    assert 0.07 <= t63 <= 0.12  # PX4 + SIH: 63 % after ~90 ms (35 ms delay + 55 ms lag)
    assert w.max() < 0.2 * 1.25  # overshoot below 25 %
    assert w[-1] == pytest.approx(0.2, rel=0.05)  # the integrator removes the damping's error


def test_zero_rates_hold_zero_and_the_loop_is_pure() -> None:
    w = response((0.0, 0.0, 0.0), 0.2)
    assert np.all(w == 0.0)


def test_at_zero_thrust_the_rate_cannot_change() -> None:
    s = airborne()._replace(thrust_n=0.0, omega_frd_rad_s=(1.0, 0.0, 0.0))
    rng = np.random.default_rng(0)
    for _ in range(100):
        s = step(VCFG, PARAMS, s, 0.0, (0.0, 0.0, 0.0), 0.001, rng)
    assert s.omega_frd_rad_s[0] == pytest.approx(1.0 * math.exp(-1.0 * 0.1), rel=0.02)  # damping


def test_a_big_step_is_slower_than_a_small_one_scaled() -> None:
    """Saturation: a 3.5 rad/s step (motors at their range) takes longer to 63 % than 0.2."""
    small = response((0.2, 0.2, 0.0), 0.5)[:, 0] / 0.2
    big = response((3.5, 3.5, 0.0), 0.5)[:, 0] / 3.5
    assert np.argmax(big >= 0.63) > np.argmax(small >= 0.63)


def test_the_allocator_lowers_thrust_for_torque_never_raises_it() -> None:
    t, a = rateloop.allocate(0.95, (0.2, 0.1, 0.0))
    assert t == pytest.approx(0.7) and a == pytest.approx((0.2, 0.1, 0.0))
    t, a = rateloop.allocate(0.1, (0.2, 0.2, 0.0))
    assert t == pytest.approx(0.1) and abs(a[0]) + abs(a[1]) == pytest.approx(0.1)


def test_the_mock_flies_its_own_modes_on_the_px4_loop() -> None:
    ap = Autopilot(PX4SIH)
    cl = Client(ap)
    assert cl.ack(400, 1) == 0 and cl.ack(22) == 0  # arm, AUTO.TAKEOFF
    cl.run(8.0)
    assert ap.mode == Mode.HOLD and ap.vehicle.plant.p_ned_m[2] == pytest.approx(-2.5, abs=0.3)
    assert cl.ack(20) == 0  # RTL: home and land
    cl.run(25.0)
    assert ap.vehicle.on_ground and not ap.armed
