"""What the vehicle adds to the plant: thrust scale, rate lag and limits, ground contact."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sitl_mock import dynamics
from sitl_mock.config import VehicleConfig
from sitl_mock.dynamics import PlantParams
from sitl_mock.vehicle import initial_vehicle_state, step

PARAMS = PlantParams()  # 0.53 kg, no disturbance
HOVER_NORM = 0.53 * 9.81 / 10.4


def fly(vcfg: VehicleConfig, thrust_norm: float, omega=(0.0, 0.0, 0.0), seconds: float = 1.0,
        state=None):
    rng = np.random.default_rng(0)
    s = state or initial_vehicle_state()
    for _ in range(round(seconds / 0.001)):
        s = step(vcfg, PARAMS, s, thrust_norm, omega, 0.001, rng)
    return s


def test_zero_thrust_on_ground_stays_on_ground() -> None:
    s = fly(VehicleConfig(), 0.0)
    assert s.on_ground and s.plant.p_ned_m == (0.0, 0.0, 0.0) and s.plant.v_ned_m_s == (0, 0, 0)


def test_without_ground_contact_it_falls_as_the_bare_plant() -> None:
    vcfg = VehicleConfig(ground_contact=False, rate_tau_s=0.0)
    s = fly(vcfg, 0.0)
    bare = dynamics.initial_state()
    for _ in range(1000):
        bare = dynamics.step(PARAMS, bare, 0.0, (0.0, 0.0, 0.0), 0.001, np.random.default_rng(0))
    assert s.plant.p_ned_m == pytest.approx(bare.p_ned_m)
    assert s.plant.p_ned_m[2] == pytest.approx(0.5 * 9.81, rel=0.01)


def test_normalized_thrust_maps_to_newtons_through_thrust_max() -> None:
    s = fly(VehicleConfig(), 0.75, seconds=0.01)
    assert s.thrust_n == pytest.approx(0.75 * 10.4)
    assert fly(VehicleConfig(), 3.0, seconds=0.001).thrust_n == pytest.approx(10.4)  # clamped


def test_hover_thrust_holds_altitude_in_the_air() -> None:
    vcfg = VehicleConfig(ground_contact=False)
    s = fly(vcfg, HOVER_NORM, seconds=2.0)
    assert abs(s.plant.p_ned_m[2]) < 1e-6


def test_more_than_hover_lifts_off() -> None:
    s = fly(VehicleConfig(), 0.6, seconds=1.0)
    assert not s.on_ground and s.plant.p_ned_m[2] < -0.1


def test_rate_loop_is_a_first_order_lag() -> None:
    vcfg = VehicleConfig(ground_contact=False, rate_tau_s=0.02)
    s = fly(vcfg, HOVER_NORM, omega=(1.0, 0.0, 0.0), seconds=0.02)
    assert s.omega_frd_rad_s[0] == pytest.approx(1.0 - np.exp(-1.0), abs=1e-3)


def test_rates_are_clamped_to_the_limits() -> None:
    vcfg = VehicleConfig(ground_contact=False, rate_tau_s=0.0)
    s = fly(vcfg, HOVER_NORM, omega=(10.0, -10.0, 10.0), seconds=0.001)
    assert s.omega_frd_rad_s == (3.8, -3.8, 3.5)


def test_touchdown_stops_on_the_ground_level() -> None:
    air = fly(VehicleConfig(), 0.7, seconds=1.0)
    assert not air.on_ground
    s = fly(VehicleConfig(), 0.0, seconds=3.0, state=air)
    assert s.on_ground and s.plant.p_ned_m[2] == 0.0 and s.plant.r_body_to_ned[8] == 1.0


def test_dynamics_defaults_unchanged() -> None:
    # The in-process simulation relies on dynamics.py as the lead wrote it.
    assert dataclasses.asdict(PlantParams())["disturbance"] is False
