"""MAVLink 2 signing against a real ``sitl-mock --signing-key`` process on 127.0.0.1.

The attack: 1 000 setpoints and commands that would arm the vehicle and climb it at full
thrust, unsigned, signed with a wrong key, or replayed (captured frames older than the last one
the mock accepted, and exact copies of frames it accepted), sent from another socket.  None is
applied: the mock counts each one, the attacker gets no reply, the vehicle stays disarmed on the
ground.  Then the key holder arms, enters OFFBOARD with a setpoint stream and climbs.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.launch import ROOT, start_mock
from sitl_mock.signing import Verifier, timestamp_10us

from .mavclient import (
    MAIN_AUTO,
    MAIN_OFFBOARD,
    SUB_LOITER,
    Client,
    arm_msg,
    custom_mode,
    offboard_msg,
    rates_setpoint,
)

pytestmark = [pytest.mark.faults, pytest.mark.integration]

KEY = bytes.fromhex("5a" * 16 + "c3" * 16)
WRONG_KEY = bytes(32)
N_ATTACK = 1000
BATCH = 50  # attack datagrams between two ping round trips (no kernel buffer overflow)


def _key_file(tmp_path: Path, key: bytes = KEY, mode: int = 0o600) -> Path:
    path = tmp_path / "signing.key"
    path.write_text(key.hex() + "\n")
    os.chmod(path, mode)
    return path


def _attack_payloads() -> list[object]:
    """What an attacker wants: arm, OFFBOARD, full thrust, a position far up (cycled)."""
    return [arm_msg(), offboard_msg(), rates_setpoint(1.0, 0.0, 0.0, 0.0),
            mavlink.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1101_1111_1000, 0, 0, -50,
                0, 0, 0, 0, 0, 0, 0, 0),
            mavlink.MAVLink_command_int_message(1, 1, 0, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0,
                                                0, 0, 0, 0, 0, 0, 600.0)]


def test_key_file_readable_by_others_is_refused_with_one_line(tmp_path: Path) -> None:
    path = _key_file(tmp_path, mode=0o644)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    res = subprocess.run([sys.executable, "-m", "sitl_mock", "--signing-key", str(path),
                          "--bind", "127.0.0.1", "--onboard-port", "0", "--gcs-port", "0"],
                         capture_output=True, text=True, timeout=30, env=env, cwd=str(ROOT),
                         check=False)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "accessible by group or others" in lines[0], res.stderr
    assert KEY.hex() not in res.stderr + res.stdout


def test_signed_mock_signs_everything_and_never_logs_the_key(tmp_path: Path) -> None:
    mock = start_mock("--signing-key", str(_key_file(tmp_path)), "--target-rate", "20")
    verifier = Verifier(KEY, timestamp_10us(time.time()))
    try:
        with Client(("127.0.0.1", mock.onboard_port), mock.onboard_remote) as c:
            frames: list[bytes] = []
            deadline = time.monotonic() + 1.5
            c.sock.settimeout(0.2)
            while time.monotonic() < deadline:
                try:
                    frames.append(c.sock.recvfrom(65535)[0])
                except TimeoutError:
                    pass
    finally:
        _out, err = mock.stop()
    assert len(frames) > 50
    verdicts = [verifier.check(f) for f in frames]  # one frame per datagram from the mock
    assert verdicts.count(None) == len(frames), {v: verdicts.count(v) for v in set(verdicts)}
    assert {f[5] for f in frames} == {1, 2}  # the autopilot and the target both sign
    assert KEY.hex() not in err and KEY.hex()[:16] not in err


def test_thousand_forged_or_replayed_setpoints_are_not_applied_and_signed_flight_climbs(
        tmp_path: Path) -> None:
    mock = start_mock("--signing-key", str(_key_file(tmp_path)), "--no-target")
    dest = ("127.0.0.1", mock.onboard_port)
    try:
        with Client(dest, mock.onboard_remote, key=KEY) as legit, \
                Client(dest, key=None) as attacker:
            assert legit.ping(), "signed PING not answered"
            # Frames the key holder signed but the mock never got (captured elsewhere), then
            # frames the mock did accept: both are older than what the mock last accepted.
            payloads = _attack_payloads()
            captured = [legit.pack(payloads[i % len(payloads)]) for i in range(200)]
            accepted = []
            for _ in range(5):
                assert legit.ping()
                accepted.append(legit.pack(mavlink.MAVLink_ping_message(1, 99, 0, 0)))
                legit.send_raw(accepted[-1])
                legit.sent += 1
            assert legit.ping()
            forger = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            forger.signing.secret_key = WRONG_KEY
            forger.signing.sign_outgoing = True
            forger.signing.timestamp = timestamp_10us(time.time()) + 10**9  # far future
            unsigned = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            attack: list[bytes] = []
            for i in range(N_ATTACK):
                msg = payloads[i % len(payloads)]
                if i % 3 == 0:
                    attack.append(bytes(msg.pack(unsigned)))
                elif i % 3 == 1:
                    attack.append(bytes(msg.pack(forger)))
                else:
                    pool = captured if i % 2 else accepted
                    attack.append(pool[(i // 3) % len(pool)])
            for k in range(0, N_ATTACK, BATCH):
                for data in attack[k:k + BATCH]:
                    attacker.send_raw(data)
                assert legit.ping(), "the key holder lost the link during the attack"
            attacker.poll(0.3)
            assert attacker.received == 0 and attacker.bad == 0  # not a single reply
            hb = legit.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1,
                                3.0)
            assert hb is not None and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            assert hb.custom_mode == custom_mode(MAIN_AUTO, SUB_LOITER)
            assert not [m for m in legit.inbox if m.get_type() == "COMMAND_ACK"]
            lp = legit.wait_for(lambda m: m.get_type() == "LOCAL_POSITION_NED", 2.0)
            assert lp is not None and abs(lp.z) < 0.01 and abs(lp.vz) < 0.01

            # The key holder flies: setpoint stream, arm, OFFBOARD, climb.
            def stream() -> None:
                legit.send(rates_setpoint(0.7))

            legit.wait_for(lambda m: False, 0.3, each=stream)
            assert legit.command(400, 1, 0, each=stream) == mavlink.MAV_RESULT_ACCEPTED
            assert legit.command(176, 1, MAIN_OFFBOARD, 0, each=stream) == \
                mavlink.MAV_RESULT_ACCEPTED
            climbed = legit.wait_for(
                lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.z < -1.0, 10.0, each=stream)
            assert climbed is not None, "signed client did not climb"
            hb = legit.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1,
                                2.0, each=stream)
            assert hb is not None and hb.custom_mode == custom_mode(MAIN_OFFBOARD)
            assert legit.bad == 0  # every frame from the mock verified with the key
            n_legit = legit.sent
    finally:
        _out, err = mock.stop()
    assert mock.proc.returncode == 0, err[-2000:]
    c = mock.counters(err)
    refused = c["unsigned"] + c["bad_signature"] + c["replayed"]
    assert refused == N_ATTACK, c
    assert c["unsigned"] == 334 and c["bad_signature"] == 333 and c["replayed"] == 333, c
    assert c["ok"] == n_legit, c  # everything accepted came from the key holder
    assert c["onboard_datagrams"] == n_legit + N_ATTACK, c
