"""``companion run`` flies a real PX4 SITL (SIH) end to end: real processes, real UDP, real PX4.

One flight per module (PX4 at ``--speed 1``, lockstep simulated time), in its own network
namespace: connect, OFFBOARD, arm, take-off, track the builtin reference for 8 s, AUTO.LAND,
disarm.  Then, from the companion's JSON summary, its tlog (read with pymavlink) and its sidecar:
it landed without a failsafe, sent only SET_ATTITUDE_TARGET body-rate setpoints (type_mask 128)
with known causes, PX4's heartbeats went OFFBOARD then AUTO.LAND, and the PX4 link details of
issue 12 item 6 hold (ACK-driven arming, duplicate ACKs quiet, CURRENT_MODE decoded, unused
streams off).

Tracking accuracy is checked only loosely (``RMSE_BOUND_M``): the controller and
configs/px4_sitl.toml are being re-tuned for PX4.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest

from companion.core.trigger import CAUSES
from tests.px4.records import (
    autopilot_clock,
    is_autopilot,
    is_companion,
    px4_mode,
    sidecar_records,
    tlog_messages,
)
from tests.px4.sitl import px4_sitl

pytestmark = [pytest.mark.integration, pytest.mark.px4]

DURATION_S = 8.0  # tracking time of the flight, s (autopilot time)
SPEED = 1.0  # PX4 lockstep speed factor (real time: at 2-4x the companion's own latency, multiplied by the speed, tripped the supervisor in most flights on this 2-core machine; docs/px4-sitl.md)
# TODO(issue 12, lead): tighten to the target (rmse_ep_m <= 0.08 m, and max_tilt_deg <=
# 35) once configs/px4_sitl.toml is the identified PX4 profile.  The committed controller tracks
# PX4 at 0.9-4.1 m (ten flights of this test's flight, 2026-12-15).
RMSE_BOUND_M = 5.0  # loose sanity bound on rmse_ep_m, m: catches a lost vehicle, not a poor tune
# causes a setpoint may carry: the trigger's (companion/core/trigger.py) and the flight core's
FLIGHT_CAUSES = {"entry", "spoolup", "resend"}  # entry stream before OFFBOARD; take-off thrust
# ramp; a setpoint PX4's ATTITUDE_TARGET did not echo, sent again (companion/flight/delivery.py)
ODOMETRY, SET_MESSAGE_INTERVAL, DO_SET_MODE, ARM_DISARM = 331, 511, 176, 400
STREAM_OFF_LAG_MS = 1000  # PX4 time from the ACK of "ODOMETRY off" to its last frame: PX4's
#                           mavlink thread applies it (and takes datagrams late when loaded)


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    log = tmp_path_factory.mktemp("px4_flight")
    with px4_sitl(speed=SPEED, log_dir=log) as run:
        proc = run.ns.run([sys.executable, "-m", "companion", "run", "--target", run.onboard_url,
                           "--config", "configs/px4_sitl.toml", "--reference", "builtin",
                           "--duration", f"{DURATION_S:g}", "--log", str(log), "--json"],
                          timeout_s=600)
    assert proc.stdout.strip(), f"no JSON summary (rc {proc.returncode}):\n{proc.stderr[-3000:]}"
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    msgs = tlog_messages(Path(summary["tlog"]))
    return {"rc": proc.returncode, "stderr": proc.stderr, "summary": summary, "msgs": msgs,
            "clock": autopilot_clock(msgs), "sidecar": sidecar_records(Path(summary["sidecar"])),
            "log": log}


def _why(flight: dict[str, Any]) -> str:
    return f"reason: {flight['summary'].get('reason')}\n{flight['stderr'][-2500:]}"


def test_connects_arms_takes_off_tracks_lands_and_disarms(flight: dict[str, Any]) -> None:
    s = flight["summary"]
    assert flight["rc"] == 0, _why(flight)
    assert s["landed"] is True and s["reason"] == "landed and disarmed", _why(flight)
    assert s["offboard_failsafes"] == 0
    assert s["tracking_s"] >= DURATION_S - 0.02
    assert "Traceback" not in flight["stderr"]


def test_tracking_is_sane(flight: dict[str, Any]) -> None:
    s = flight["summary"]
    assert s["rmse_ep_m"] is not None and math.isfinite(s["rmse_ep_m"]), _why(flight)
    assert s["rmse_ep_m"] < RMSE_BOUND_M, s["rmse_ep_m"]
    took_off = [m for m in flight["msgs"] if is_autopilot(m) and m.get_type() == "LOCAL_POSITION_NED"
                and m.z < -1.0]
    assert took_off, "PX4's local position never rose 1 m above the ground"


def test_only_body_rate_setpoints_with_known_causes_are_sent(flight: dict[str, Any]) -> None:
    s = flight["summary"]
    setpoints = [m for m in flight["msgs"] if is_companion(m) and m.get_type() == "SET_ATTITUDE_TARGET"]
    assert len(setpoints) == s["setpoints_transmitted"] == s["setpoints_sent"] > 0
    assert all(m.type_mask == 128 for m in setpoints)
    for m in setpoints:
        rates = (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate, m.thrust)
        assert all(math.isfinite(x) for x in rates) and 0.0 <= m.thrust <= 1.0
    decided = [r for r in flight["sidecar"] if r.get("kind") == "flight_setpoint"]
    assert len(decided) == len(setpoints)
    causes = {r["cause"] for r in decided}
    assert causes <= set(CAUSES) | FLIGHT_CAUSES, causes
    assert {"entry", "initial"} <= causes
    assert set(s["sent_by_cause"]) == causes


def test_px4_heartbeats_show_offboard_then_auto_land(flight: dict[str, Any]) -> None:
    modes: list[tuple[str, bool]] = []
    for m in flight["msgs"]:
        if is_autopilot(m) and m.get_type() == "HEARTBEAT":
            state = (px4_mode(m.custom_mode), bool(m.base_mode & 128))
            if not modes or modes[-1] != state:
                modes.append(state)
    names = [name for name, _ in modes]
    assert "OFFBOARD" in names, modes
    first = names.index("OFFBOARD")
    after = [st for st in modes[first:] if st[0] != "OFFBOARD"]
    assert after and after[0] == ("AUTO.LAND", True), modes  # left OFFBOARD only for our LAND
    assert ("OFFBOARD", True) in modes[first:]  # armed in OFFBOARD
    assert modes[-1][1] is False  # and disarmed at the end


def _first_input(sidecar: list[dict[str, Any]], pred: Any) -> int | None:
    return next((r["seq"] for r in sidecar if r.get("kind") == "flight_input" and pred(r)), None)


def _note_seq(sidecar: list[dict[str, Any]], text: str) -> int | None:
    return next((r["seq"] for r in sidecar if r.get("kind") == "note" and text in r["text"]), None)


def test_arming_and_take_off_follow_the_first_of_ack_and_heartbeat(flight: dict[str, Any]) -> None:
    """PX4 ACKs at once but shows the new state in its next 1 Hz heartbeat: the flight core moves
    on the first of the two (issue 12 item 6).  Checked on the inputs the core was fed, in order."""
    side = flight["sidecar"]
    offboard_ack = _first_input(side, lambda r: r["type"] == "CommandAck"
                                and r["data"]["command"] == DO_SET_MODE and r["data"]["accepted"])
    offboard_hb = _first_input(side, lambda r: r["type"] == "ModeChanged"
                               and r["data"]["mode"] == "OFFBOARD")
    arming = _note_seq(side, "arming")
    assert offboard_ack is not None and arming is not None, _why(flight)
    assert arming == min(x for x in (offboard_ack, offboard_hb) if x is not None)
    arm_ack = _first_input(side, lambda r: r["type"] == "CommandAck"
                           and r["data"]["command"] == ARM_DISARM and r["data"]["accepted"])
    armed_hb = _first_input(side, lambda r: r["type"] == "ArmedChanged" and r["data"]["armed"])
    assert arm_ack is not None
    if armed_hb is None or arm_ack < armed_hb:  # PX4's usual order: the ACK first
        assert _note_seq(side, "arm accepted (COMMAND_ACK)") == arm_ack
    else:
        assert _note_seq(side, "armed; taking off") == armed_hb


def test_px4s_duplicate_set_mode_acks_are_not_counted_as_unexpected(flight: dict[str, Any]) -> None:
    acks = [m for m in flight["msgs"] if is_autopilot(m) and m.get_type() == "COMMAND_ACK"
            and m.command == DO_SET_MODE]
    assert len(acks) >= 4, "PX4 sends two ACKs per DO_SET_MODE (OFFBOARD, AUTO.LAND)"
    assert "unexpected_ack" not in flight["summary"]["link_counters"]


def test_current_mode_is_decoded_and_recorded(flight: dict[str, Any]) -> None:
    current = [m for m in flight["msgs"] if is_autopilot(m) and m.get_type() == "CURRENT_MODE"]
    assert current, "no CURRENT_MODE (436) in the tlog: the codec dropped it"
    assert "OFFBOARD" in {px4_mode(m.custom_mode) for m in current}


def test_unused_streams_are_switched_off(flight: dict[str, Any]) -> None:
    msgs, clock = flight["msgs"], flight["clock"]
    asked = [i for i, m in enumerate(msgs) if is_companion(m) and m.get_type() == "COMMAND_LONG"
             and m.command == SET_MESSAGE_INTERVAL and int(m.param1) == ODOMETRY]
    assert asked and msgs[asked[0]].param2 == -1.0
    acked = next(i for i in range(asked[0], len(msgs)) if is_autopilot(msgs[i])
                 and msgs[i].get_type() == "COMMAND_ACK" and msgs[i].command == SET_MESSAGE_INTERVAL)
    assert msgs[acked].result == 0
    t_off = clock[acked]
    late = [clock[i] for i in range(acked, len(msgs)) if is_autopilot(msgs[i])
            and msgs[i].get_type() == "ODOMETRY" and clock[i] is not None
            and clock[i] > t_off + STREAM_OFF_LAG_MS]
    assert not late, f"ODOMETRY still streamed at {late[:3]} ms (off at {t_off} ms)"
    assert any(is_autopilot(m) and m.get_type() == "ATTITUDE_TARGET" for m in msgs[acked:])  # kept
