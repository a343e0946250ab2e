"""Process faults with a real PX4 SITL: what PX4 does when the companion dies, and what the
companion does when PX4 restarts (the PX4 versions of tests/faults/test_companion_process_faults.py).

Each test runs PX4 (``--speed 1``), a passive observer on PX4's GCS link (tests/px4/observer.py:
modes and arming as JSON lines, CURRENT_MODE at 50 Hz) and ``companion run`` in one private
network namespace.

* kill -9 of the companion in flight: PX4 leaves OFFBOARD after its offboard-loss timeout
  COM_OF_LOSS_T counted from the last setpoint, within a margin, and flies its failsafe; the
  companion's tlog and sidecar read to their last record.  COM_OF_LOSS_T is set to PX4's default
  of 1 s (of PX4 time) first: PX4's SITL start script stretches it to speed x 1 s, and in 4 s of
  a held last setpoint a vehicle can reach the ground (then PX4 disarms instead: measured);
* PX4 killed (-9) in flight and started again in the same namespace, as the same instance: the
  companion stops transmitting, never arms the new PX4 nor puts it in OFFBOARD, and exits with
  status 1 and the reason.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from tests.px4.records import (
    autopilot_clock,
    is_autopilot,
    is_companion,
    observer_records,
    only_file,
    sidecar_records,
    tlog_messages,
)
from tests.px4.sitl import Px4Run, kill_group, px4_sitl

pytestmark = [pytest.mark.faults, pytest.mark.integration, pytest.mark.px4]

SPEED = 1.0  # real time (see test_px4_flight.py)
COM_OF_LOSS_T_S = 1.0  # PX4's offboard-loss timeout (its default), s of PX4 time
LOSS_MARGIN_MS = 300  # PX4 time: its 10 Hz health checks and failsafe reaction after the timeout,
#                       and the observer's 50 Hz CURRENT_MODE
ECHO_PERIOD_MS = 20  # the observer's ATTITUDE_TARGET period (50 Hz), PX4 time
FAILSAFE_MODES = {"AUTO.RTL", "AUTO.LOITER", "AUTO.LAND", "POSCTL", "ALTCTL"}
IN_FLIGHT = "take-off altitude reached"  # the companion has climbed to 2 m in OFFBOARD
SET_ATTITUDE_TARGET, COMMAND_LONG, HEARTBEAT = "SET_ATTITUDE_TARGET", "COMMAND_LONG", "HEARTBEAT"


class Companion:
    """``companion run`` in the namespace; its stderr (progress lines) read by a thread."""

    def __init__(self, run: Px4Run, log: Path, *extra: str) -> None:
        self.proc = run.ns.popen(
            [sys.executable, "-m", "companion", "run", "--target", run.onboard_url,
             "--config", "configs/px4_sitl.toml", "--reference", "builtin", "--log", str(log),
             "--json", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.in_flight = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line)
            if IN_FLIGHT in line:
                self.in_flight.set()

    def text(self) -> str:
        return "".join(self.lines)

    def wait_in_flight(self, timeout_s: float = 120.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.in_flight.wait(0.2):
            assert self.proc.poll() is None, "companion ended before flying:\n" + self.text()[-3000:]
            assert time.monotonic() < deadline, "companion never flew:\n" + self.text()[-3000:]

    def summary(self, timeout_s: float = 120.0) -> dict[str, Any]:
        assert self.proc.stdout is not None
        timer = threading.Timer(timeout_s, lambda: kill_group(self.proc))
        timer.start()
        try:
            out = self.proc.stdout.read()
            self.proc.wait()
        finally:
            timer.cancel()
        self._thread.join(timeout=5)
        assert out.strip(), "no JSON summary:\n" + self.text()[-3000:]
        return json.loads(out.strip().splitlines()[-1])


def _wait_for(path: Path, pred: Any, timeout_s: float) -> dict[str, Any] | None:
    """First observer record with ``pred(record)``, polling the file (wall-clock timeout only)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for rec in observer_records(path):
            if pred(rec):
                return rec
        time.sleep(0.05)
    return None


def _rates(m: Any) -> tuple[float, float, float]:
    return (float(m.body_roll_rate), float(m.body_pitch_rate), float(m.body_yaw_rate))


def _wait_for_exit_from_offboard(path: Path, timeout_s: float) -> dict[str, Any] | None:
    """The first CURRENT_MODE record out of OFFBOARD after one in it (same PX4 boot)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        seen = False
        for rec in observer_records(path, "mode"):
            if rec["mode"] == "OFFBOARD":
                seen = True
            elif seen and rec["boot"] == 0:
                return rec
        time.sleep(0.05)
    return None


def test_kill9_of_the_companion_in_flight_hands_px4_to_its_offboard_loss_failsafe(
        tmp_path: Path) -> None:
    obs = tmp_path / "observer.jsonl"
    with px4_sitl(speed=SPEED, log_dir=tmp_path) as run:
        run.observer(obs, "--set", f"COM_OF_LOSS_T={COM_OF_LOSS_T_S}")
        assert _wait_for(obs, lambda r: r["k"] == "param" and r["id"] == "COM_OF_LOSS_T"
                         and r["value"] == COM_OF_LOSS_T_S, 60.0), "COM_OF_LOSS_T not set"
        comp = Companion(run, tmp_path, "--duration", "300")
        comp.wait_in_flight()
        assert _wait_for(obs, lambda r: r["k"] == "mode" and r["mode"] == "OFFBOARD", 30.0), \
            "PX4 never reported OFFBOARD on its GCS link"
        beats = observer_records(obs, "hb")
        assert comp.proc.poll() is None, "companion ended early:\n" + comp.text()[-3000:]
        assert beats[-1]["armed"] and beats[-1]["mode"] == "OFFBOARD", beats[-1]
        comp.proc.send_signal(signal.SIGKILL)
        comp.proc.wait(timeout=10)
        left = _wait_for_exit_from_offboard(obs, 60.0)
        time.sleep(1.0)  # PX4 flies its failsafe a while (the observer keeps recording)
        assert run.px4.running, "PX4 died"
        px4_log = run.px4.output()
    assert comp.proc.returncode == -signal.SIGKILL
    assert left is not None, "PX4 stayed in OFFBOARD after the companion died"
    values = {r["value"] for r in observer_records(obs, "param")}
    assert values == {COM_OF_LOSS_T_S}, values  # PX4 kept it all along
    loss_ms = round(COM_OF_LOSS_T_S * 1000)
    # When did PX4 take the companion's last setpoint?  PX4 echoes the body rates of the newest
    # rate setpoint it took in ATTITUDE_TARGET (observed at 50 Hz): the first echo of the last
    # setpoint's rates.  Trailing setpoints with equal rates (keep-alives) cannot be told apart:
    # their span is added to the bound.  Timing PX4 by its own echo, not by the sender, keeps a
    # loaded machine (PX4 taking datagrams late) from failing the test.
    msgs = tlog_messages(only_file(tmp_path, ".tlog"))
    clock = autopilot_clock(msgs)
    sent = [i for i, m in enumerate(msgs) if is_companion(m) and m.get_type() == SET_ATTITUDE_TARGET]
    assert len(sent) > 50 and clock[sent[-1]] is not None
    rates = [_rates(msgs[i]) for i in sent]
    run_start = len(sent) - 1
    while run_start > 0 and rates[run_start - 1] == rates[-1]:
        run_start -= 1
    same_ms = clock[sent[-1]] - (clock[sent[run_start]] or clock[sent[-1]])
    echoes = [r for r in observer_records(obs, "rates_sp") if r["boot"] == 0 and r["t_ms"]
              is not None and r["t_ms"] <= left["t_ms"] and tuple(r["rates"]) == rates[-1]]
    assert echoes, f"PX4 never echoed the last setpoint's body rates {rates[-1]}"
    waited_ms = left["t_ms"] - echoes[-1]["t_ms"]
    assert loss_ms - ECHO_PERIOD_MS - 10 <= waited_ms <= loss_ms + LOSS_MARGIN_MS + same_ms, \
        (waited_ms, loss_ms, same_ms)
    # and never before the timeout counted from when it was sent (PX4 time of its state sample)
    assert left["t_ms"] - clock[sent[-1]] >= loss_ms - 10
    assert left["mode"] in FAILSAFE_MODES and left["intended"] == "OFFBOARD", left
    beats = [r for r in observer_records(obs, "hb") if r["t_ms"] and r["t_ms"] >= left["t_ms"]]
    assert beats and beats[0]["armed"], "PX4 disarmed instead of flying its failsafe"
    assert "Failsafe activated" in px4_log
    # the records up to the kill: tlog whole to its last record (read above), sidecar lines whole
    lines = sidecar_records(only_file(tmp_path, ".tlog").with_suffix(".jsonl"))
    assert any(r.get("kind") == "flight_setpoint" for r in lines)
    assert any(r.get("kind") == "step" or r.get("k") == "step" for r in lines)


def test_px4_restarted_in_flight_is_never_armed_or_put_in_offboard_again(tmp_path: Path) -> None:
    obs = tmp_path / "observer.jsonl"
    with px4_sitl(speed=SPEED, log_dir=tmp_path) as run:
        run.observer(obs)
        comp = Companion(run, tmp_path, "--duration", "300")
        comp.wait_in_flight()
        time.sleep(0.5)
        assert comp.proc.poll() is None, "companion ended early:\n" + comp.text()[-3000:]
        run.restart_px4()  # kill -9, then a new PX4: same namespace, instance and work dir
        t_ready = time.time()
        s = comp.summary()
        time.sleep(2.0)  # the new PX4 keeps running (8 s of its time): nothing may arm it
        assert run.px4.running, "the new PX4 died"
    text = comp.text()
    assert comp.proc.returncode == 1, text[-3000:]
    assert "Traceback" not in text
    assert s["landed"] is False
    reason = s["reason"]
    if s["autopilot_rebooted"]:
        assert "rebooted" in reason or "restarted" in reason, reason
    else:  # heard nothing for the heartbeat timeout first (a slow restart)
        assert "lost" in reason, reason
    # the new PX4 (observer boot >= 1): never armed, never in OFFBOARD
    new = [r for r in observer_records(obs) if r["boot"] >= 1 and r["k"] in ("hb", "mode")]
    assert any(r["k"] == "hb" for r in new), "the observer never heard the new PX4"
    assert not [r for r in new if r["k"] == "hb" and r["armed"]], "the new PX4 was armed"
    assert "OFFBOARD" not in {r["mode"] for r in new}
    # nothing but heartbeats and stream requests went to the new PX4
    msgs = tlog_messages(only_file(tmp_path, ".tlog"))
    clock = autopilot_clock(msgs)
    peak, first_new = 0, None
    for i, t in enumerate(clock):
        if t is not None and t < peak - 3000:
            first_new = i  # time_boot_ms started over: the new PX4's first state sample
            break
        peak = max(peak, t or 0)
    if first_new is not None:
        late = msgs[first_new:]
    else:  # the companion gave up before it heard the new PX4: from its ready line on
        late = [m for m in msgs if m._timestamp >= t_ready - 0.05]
    sent = [m for m in late if is_companion(m)]
    assert not [m for m in sent if m.get_type() == SET_ATTITUDE_TARGET], "setpoints to the new PX4"
    commands = {int(m.command) for m in sent if m.get_type() == COMMAND_LONG}
    assert commands <= {511}, commands  # SET_MESSAGE_INTERVAL only: no mode change, no arming
    assert {m.get_type() for m in sent} <= {HEARTBEAT, COMMAND_LONG}
    if first_new is not None:
        assert is_autopilot(msgs[first_new])
