"""Know the link, fit the channel, make each event count: `companion run` (a real process)
against a real `sitl-mock` through the loopback fault relay (5 ms each way),
with a `[link]` capacity in the flight config.

Checks behaviour: TIMESYNC answered by the mock and turned into RTT / offset / delay estimates
(lower bounds only: the relay cannot deliver sooner than it delays), ATTITUDE_TARGET echoes
matched (a resend repeats the setpoint held), the downlink plan requested and the
streams it switches off silent, the byte figures of the summary, and a clean landing.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.flightlog.tlog import scan_tlog
from companion.link.codec import MavlinkCodec
from sitl_mock.launch import free_udp_ports, start_mock
from tests.faults.relay import FaultProfile, RelayThread
from tests.integration.test_companion_run import ROOT, companion

UPLINK = FaultProfile(delay_s=0.005)  # companion -> mock
DOWNLINK = FaultProfile(delay_s=0.005)
# No loss and no jitter: 10 ms +- 2 ms each way with 10 % loss already trips the safety
# supervisor on main before this work (control across delay is issue 13 item 3), and on a
# loaded machine 5 ms + 10 % loss did too; loss and resends are tests/test_flight_delivery.py's.
CONFIG = """extends = "{base}"
[link]
capacity_bytes_s = 16000.0     # B/s, both directions
max_share = 0.6
other_downlink_bytes_s = 2100.0  # the mock's FOLLOW_TARGET reports share the link: 20 Hz x 105 B
"""


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> dict:
    log = tmp_path_factory.mktemp("linkaware")
    cfg = log / "link.toml"
    cfg.write_text(CONFIG.format(base=ROOT / "configs" / "mock_case2.toml"))
    listen = free_udp_ports(1)[0]
    with RelayThread(("127.0.0.1", listen), None, a_to_b=UPLINK, b_to_a=DOWNLINK, seed=5) as relay:
        mock = start_mock("--speed", "1", "--seed", "3", "--target-rate", "20",
                          "--onboard-remote", f"127.0.0.1:{relay.b_port}")
        try:
            proc = companion("run", "--target", f"udpin:127.0.0.1:{listen}", "--config", str(cfg),
                             "--duration", "4", "--log", str(log), "--json", timeout_s=240.0)
        finally:
            mock.stop()
        stats = relay.stats()
    assert proc.returncode == 0, proc.stderr[-3000:]
    return {"summary": json.loads(proc.stdout.strip().splitlines()[-1]), "relay": stats}


def test_lands_without_failsafe_through_the_delayed_link(flight: dict) -> None:
    s = flight["summary"]
    assert s["landed"] is True and s["offboard_failsafes"] == 0, s["reason"]


def test_timesync_estimates_rtt_offset_and_one_way_delay(flight: dict) -> None:
    s = flight["summary"]
    ts = s["timesync"]
    assert ts["answered"] >= 5 and ts["answered"] <= ts["sent"]
    assert s["rtt_ms"]["median"] >= 2 * 5  # the relay holds each way >= 5 ms
    assert s["link_delay_ms"]["n"] > 100
    assert s["link_delay_ms"]["median"] >= 2.5  # 5 ms at least, less half the asymmetry
    assert s["link_delay_ms"]["p95"] >= s["link_delay_ms"]["median"]
    assert s["clock_offset_s"] is not None and 0.5 < s["clock_rate"] < 1.5
    side = [json.loads(line) for line in Path(s["sidecar"]).read_text().splitlines()]
    timings = [r for r in side if r.get("kind") == "flight_input" and r["type"] == "LinkTiming"]
    assert len(timings) == ts["answered"]
    assert [r for r in side if r.get("kind") == "link_summary"]


def test_echoes_confirm_setpoints_and_a_resend_repeats_the_held_one(flight: dict) -> None:
    s = flight["summary"]
    assert s["echoes"]["matched"] > 0.5 * s["setpoints_sent"]  # entry setpoints: no echo
    assert s["sent_by_cause"].get("resend", 0) == s["resends"]
    side = [json.loads(line) for line in Path(s["sidecar"]).read_text().splitlines()]
    sent = [r for r in side if r.get("kind") == "flight_setpoint"]
    for before, r in zip(sent, sent[1:]):  # a resend repeats the setpoint held
        if r["cause"] == "resend":
            assert (r["omega_frd_rad_s"], r["thrust_norm"]) == \
                (before["omega_frd_rad_s"], before["thrust_norm"])


def test_downlink_plan_is_requested_and_the_rest_switched_off(flight: dict) -> None:
    s = flight["summary"]
    plan = s["downlink_plan"]
    assert plan is not None and plan["limited"] and plan["state_hz"] >= 50.0  # 1 / dt_max_s
    codec = MavlinkCodec(255, 0)
    scan = scan_tlog(Path(s["tlog"]))
    requests, t_last_request, imu_times = {}, 0.0, []
    for i in range(scan.n_frames):
        msgid = int(scan.msgid[i])
        if msgid == 76:  # COMMAND_LONG
            msg = codec.decode(scan.frame(i)).frames[0].msg
            if msg.command == 511:
                requests[int(msg.param1)] = msg.param2
                t_last_request = scan.t_us[i] / 1e6
        elif msgid == 105:  # HIGHRES_IMU, a mock default the plan switches off
            imu_times.append(scan.t_us[i] / 1e6)
    assert requests[32] == pytest.approx(1e6 / plan["state_hz"], abs=1)  # LOCAL_POSITION_NED
    assert requests[83] == 100_000  # ATTITUDE_TARGET at 10 Hz (the echo)
    assert requests[1] == -1 and requests[105] == -1  # SYS_STATUS, HIGHRES_IMU off
    assert not [t for t in imu_times if t > t_last_request + 2.0]


def test_summary_counts_both_directions_over_one_time_base(flight: dict) -> None:
    s = flight["summary"]
    up, down, cap = s["uplink_bytes_per_s"], s["downlink_bytes_per_s"], 16000.0
    assert up > 0 and down > up
    assert s["link_share"] == pytest.approx((up + down) / cap)
    assert s["link_share"] <= 0.6 * 1.1  # the plan is an upper bound (full payloads)
