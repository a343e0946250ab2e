"""The real MAVSDK client (v4 native binding, asyncio API) flies a ``sitl-mock`` process.

MAVSDK listens with ``udpin://0.0.0.0:PORT`` as it does for a PX4 SITL; the mock speaks first to
that port.  Connect, discover, read telemetry and health, arm, offboard body rates + thrust,
climb, stop offboard (PX4 goes to HOLD), land, auto-disarm.  Wall-clock timeouts are generous: the
mock runs in real time here because MAVSDK's own timeouts are in wall-clock time.
"""

from __future__ import annotations

import asyncio

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import AttitudeRate, OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from sitl_mock.launch import start_mock

pytestmark = [pytest.mark.integration, pytest.mark.slow]


async def _first(agen, timeout_s: float = 10.0):
    async def get():
        async for item in agen:
            return item
    try:
        return await asyncio.wait_for(get(), timeout_s)
    finally:
        await agen.aclose()


async def _wait_for(agen, pred, timeout_s: float):
    async def get():
        async for item in agen:
            if pred(item):
                return item
    try:
        return await asyncio.wait_for(get(), timeout_s)
    finally:
        await agen.aclose()


async def _fly(port: int) -> dict:
    seen: dict = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(f"udpin://0.0.0.0:{port}")
        system = await sdk.first_autopilot(timeout_s=20.0)
        assert system is not None, "MAVSDK found no autopilot"
        seen["sysid"] = await system.get_system_id()
        tel = TelemetryAsync(system)
        action = ActionAsync(system)
        offboard = OffboardAsync(system)

        health = await _wait_for(
            tel.subscribe_health(),
            lambda h: h.is_local_position_ok and h.is_global_position_ok and h.is_armable
            and h.is_home_position_ok, 20.0)
        seen["health"] = health
        seen["position"] = await _first(tel.subscribe_position())
        seen["velocity"] = await _first(tel.subscribe_velocity_ned())
        seen["euler"] = await _first(tel.subscribe_attitude_euler())
        seen["armed0"] = await _first(tel.subscribe_armed())
        seen["mode0"] = await _first(tel.subscribe_flight_mode())
        seen["landed0"] = await _first(tel.subscribe_landed_state())

        await action.arm()
        seen["armed1"] = await _wait_for(tel.subscribe_armed(), lambda a: a, 10.0)

        await offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, 0.62))
        await offboard.start()
        seen["mode_offboard"] = await _wait_for(
            tel.subscribe_flight_mode(), lambda m: m.name == "OFFBOARD", 10.0)
        seen["climb"] = await _wait_for(
            tel.subscribe_position(), lambda p: p.relative_altitude_m > 1.5, 15.0)
        await offboard.stop()
        seen["mode_hold"] = await _wait_for(
            tel.subscribe_flight_mode(), lambda m: m.name == "HOLD", 10.0)
        seen["in_air"] = await _first(tel.subscribe_in_air())

        await action.land()
        seen["mode_land"] = await _wait_for(
            tel.subscribe_flight_mode(), lambda m: m.name == "LAND", 10.0)
        seen["disarmed"] = await _wait_for(tel.subscribe_armed(), lambda a: not a, 40.0)
        seen["landed_end"] = await _first(tel.subscribe_landed_state())
    return seen


def test_mavsdk_connects_arms_flies_offboard_and_lands() -> None:
    mock = start_mock("--no-target")
    try:
        seen = asyncio.run(asyncio.wait_for(_fly(mock.onboard_remote), 120.0))
    finally:
        _out, err = mock.stop()
    assert mock.proc.returncode == 0, err[-3000:]
    assert seen["sysid"] == 1
    h = seen["health"]
    assert h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok
    assert h.is_magnetometer_calibration_ok and h.is_local_position_ok
    assert h.is_global_position_ok and h.is_home_position_ok and h.is_armable
    assert abs(seen["position"].latitude_deg - 47.397742) < 1e-5
    assert abs(seen["position"].relative_altitude_m) < 0.1
    assert abs(seen["velocity"].north_m_s) < 0.1
    assert abs(seen["euler"].roll_deg) < 1.0 and abs(seen["euler"].pitch_deg) < 1.0
    assert seen["armed0"] is False
    assert seen["mode0"].name == "HOLD"
    assert seen["landed0"].name == "ON_GROUND"
    assert seen["climb"].relative_altitude_m > 1.5
    assert seen["in_air"] is True
    assert seen["landed_end"].name == "ON_GROUND"
