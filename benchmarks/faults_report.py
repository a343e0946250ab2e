"""Fault and attack results table (issue 7): what each fault did, failsafes, counts.

Mock-side rows need no companion (they use pymavlink clients from ``tests/faults``):

* bad input: N mutated/random datagrams at each mock port (``tests/faults/mutations.py``);
* signing: 1 000 unsigned / forged / replayed setpoints and commands, then a signed flight;
* process faults: SIGKILL of a client streaming OFFBOARD setpoints (hold and land failsafes),
  restart of the mock (time_boot_ms starts over);
* link faults on the setpoint link of a pymavlink client hovering at 2 m in OFFBOARD through the
  loopback fault relay (``tests/faults/relay.py``): loss 10 % and 30 %, 50 ms delay with
  jitter, reordering, duplication, a 2 s blackout.

Companion rows (link faults between the companion and the mock, kill -9 of the companion) are
run by :func:`companion_link_fault_row` and :func:`companion_kill9_row`, which take the
companion's command line as a template (default :data:`COMPANION_CMD`, this interpreter's
``companion run ... --json``; the kill -9 row reads the records with
:func:`companion_records_check`); ``--companion-cmd`` replaces it::

    PYTHONPATH=. python benchmarks/faults_report.py [--quick] \\
        [--companion-cmd "companion run --target udpin://127.0.0.1:{listen_port} \\
                          --duration {duration_s} --log {log_dir} --quiet"]

Placeholders of the template: ``{listen_port}`` (where the mock, or the relay, sends: the
companion listens there and answers whoever sends), ``{mock_port}`` (where to send: the mock's
onboard port, or the relay's), ``{host}`` (127.0.0.1), ``{duration_s}``, ``{log_dir}``.

Columns: fault | what happened | RMSE m (position error: to the 2 m hover setpoint for the
pymavlink rows, to reference (40) for companion rows; from the mock's ground truth) |
setpoints/s (delivered to the mock) | failsafes (mode changes the mock made by itself) | counts.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MAVLINK20", "1")

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from benchmarks.faults_common import (
    Row,
    _env,
    _failsafe_events,
    _is,
    _kill,
    _rmse,
    _short,
    _truth_states,
    _wait_line,
    kill_and_time_offboard_exit,
)
from sitl_mock.codec import Decoder
from sitl_mock.launch import free_udp_ports, start_mock
from sitl_mock.signing import timestamp_10us
from sitl_mock.target import reference_ned_m
from tests.faults.mavclient import (
    MAIN_OFFBOARD,
    Client,
    arm_msg,
    custom_mode,
    offboard_msg,
    rates_setpoint,
)
from tests.faults.mutations import Mutator
from tests.faults.relay import PROFILES, FaultProfile, RelayThread

HOVER_SP_NED_M = (0.0, 0.0, -2.0)  # the streamer's setpoint


# ------------------------------------------------------------------ mock-side rows
def flood_rows(n_per_port: int, batch: int = 150, seed: int = 101) -> list[Row]:
    """n mutated datagrams at each mock port, in batches closed by a PING round trip."""
    rows = []
    mock = start_mock("--no-target")
    expected_all = Decoder().counters
    sent = 0
    states: list[str] = []
    try:
        for name, port in (("onboard", mock.onboard_port), ("gcs", mock.gcs_port)):
            expected = Decoder()
            t0 = time.monotonic()
            pings = 0
            with Client(("127.0.0.1", port)) as c:
                chunk: list[bytes] = []
                for k, dg in enumerate(Mutator(np.random.default_rng(seed)).datagrams(n_per_port)):
                    expected.decode_datagram(dg.data)
                    chunk.append(dg.data)
                    if len(chunk) == batch or k == n_per_port - 1:
                        for data in chunk:
                            c.send_raw(data)
                        chunk.clear()
                        pings += 1
                        while not c.ping(2.0):
                            pings += 1
                        c.inbox.clear()
                hb = c.wait_for(_is("HEARTBEAT"), 3.0)
                states.append("no heartbeat" if hb is None else
                              f"{'armed' if hb.base_mode & 128 else 'disarmed'} "
                              f"mode=0x{hb.custom_mode:08x}")
            alive = mock.proc.poll() is None
            expected_all.add(expected.counters)
            sent += n_per_port + pings
            e = expected.counters.as_dict()
            rows.append(Row(
                f"bad input: {n_per_port} datagrams at the {name} port",
                f"{'still running' if alive else 'DIED'}, answered every PING "
                f"({time.monotonic() - t0:.0f} s)",
                counts=_short(e, ("bad_crc", "mavlink1", "unknown_id", "truncated", "garbage",
                                  "ok")) + f" pings={pings}"))
            seed += 1
    finally:
        _out, err = mock.stop()
    c = mock.counters(err)
    total = c["onboard_datagrams"] + c["gcs_datagrams"]
    want = expected_all.as_dict()
    codec_kinds = ("bad_crc", "mavlink1", "unknown_id", "truncated", "garbage", "undecodable")
    same = all(c[k] == want[k] for k in codec_kinds)
    rows.append(Row(
        "bad input: mock totals at stop",
        f"received {total} of {sent} datagrams sent (pings included); counts by kind "
        f"{'equal' if same else 'DIFFER FROM'} the codec's on the same bytes; after each "
        f"flood: {', '.join(states)} (0x03040000 = HOLD)"
        + ("; a handler raised (see log)" if "error handling" in err else ""),
        counts=_short(c, ("invalid", "other_target", "undecodable"))))
    return rows


def signing_rows(n_attack: int = 1000) -> list[Row]:
    key = os.urandom(32)
    with tempfile.TemporaryDirectory() as tmp:
        key_path = Path(tmp) / "key"
        key_path.write_bytes(key)
        os.chmod(key_path, 0o600)
        mock = start_mock("--no-target", "--signing-key", str(key_path))
        dest = ("127.0.0.1", mock.onboard_port)
        climbed = False
        try:
            with Client(dest, mock.onboard_remote, key=key) as legit, Client(dest) as attacker:
                legit.ping()
                payloads = [arm_msg(), offboard_msg(), rates_setpoint(1.0)]
                captured = [legit.pack(payloads[i % 3]) for i in range(100)]
                legit.ping()
                forger = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
                forger.signing.secret_key = bytes(32)
                forger.signing.sign_outgoing = True
                forger.signing.timestamp = timestamp_10us(time.time()) + 10**9
                plain = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
                for i in range(n_attack):
                    msg = payloads[i % 3]
                    data = (bytes(msg.pack(plain)) if i % 3 == 0 else
                            bytes(msg.pack(forger)) if i % 3 == 1 else captured[i % 100])
                    attacker.send_raw(data)
                    if i % 50 == 49:
                        legit.ping()
                attacker.poll(0.3)
                replies = attacker.received + attacker.bad

                def stream() -> None:
                    legit.send(rates_setpoint(0.7))

                legit.wait_for(lambda m: False, 0.3, each=stream)
                legit.command(400, 1, 0, each=stream)
                legit.command(176, 1, MAIN_OFFBOARD, 0, each=stream)
                climbed = legit.wait_for(lambda m: _is("LOCAL_POSITION_NED")(m) and m.z < -1.0,
                                         10.0, each=stream) is not None
        finally:
            _out, err = mock.stop()
    c = mock.counters(err)
    refused = c["unsigned"] + c["bad_signature"] + c["replayed"]
    return [
        Row(f"signing: {n_attack} unsigned/forged/replayed arm+OFFBOARD+thrust frames",
            f"{n_attack - refused} applied, {replies} replies to the attacker; stayed disarmed",
            counts=_short(c, ("unsigned", "bad_signature", "replayed"))),
        Row("signing: signed client after the attack",
            "armed, OFFBOARD, climbed above 1 m" if climbed else "DID NOT CLIMB",
            counts=f"ok={c['ok']}"),
    ]


def _streamer(mock_port: int, listen_port: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "tests.faults.streamer", "--mock-port", str(mock_port),
         "--listen-port", str(listen_port), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_env(), cwd=str(ROOT))


def kill9_client_row(loss_action: int) -> Row:
    """SIGKILL of a pymavlink client hovering in OFFBOARD; the mock's failsafe."""
    name = {5: "hold", 4: "land"}[loss_action]
    mock = start_mock("--no-target")
    streamer = None
    happened = "client never climbed"
    try:
        with Client(("127.0.0.1", mock.gcs_port), mock.gcs_remote) as gcs:
            streamer = _streamer(mock.onboard_port, mock.onboard_remote,
                                 "--loss-action", str(loss_action))
            if _wait_line(streamer, "streamer climbed", 30.0):
                left, t_kill, t_left = kill_and_time_offboard_exit(gcs, streamer)
                if left is None:
                    happened = "STAYED IN OFFBOARD"
                else:
                    end = gcs.wait_for(
                        (lambda m: _is("HEARTBEAT")(m) and not m.base_mode & 128)
                        if loss_action == 4 else (lambda m: False), 12.0 if loss_action == 4
                        else 2.0)
                    lp = gcs.wait_for(_is("LOCAL_POSITION_NED"), 1.0)
                    tail = (f"landed and disarmed, z={lp.z:.2f} m" if end is not None
                            else f"holding at z={lp.z:.2f} m")
                    happened = (f"left OFFBOARD {t_left - t_kill} ms (mock time) after the kill "
                                f"(COM_OF_LOSS_T 1000 ms); {tail}; mock running")
    finally:
        _kill(streamer)
        _out, err = mock.stop()
    return Row(f"kill -9 of a pymavlink OFFBOARD client (COM_OBL_RC_ACT {name})", happened,
               failsafes=", ".join(_failsafe_events(err)) or "none")


def restart_row() -> Row:
    first = start_mock("--no-target")
    ports = first.same_ports_args()
    second = None
    try:
        with Client(("127.0.0.1", first.onboard_port), first.onboard_remote) as c:
            before = c.wait_for(lambda m: _is("ATTITUDE")(m) and m.time_boot_ms > 1500, 10.0)
            first.proc.send_signal(signal.SIGKILL)
            first.stop()
            second = start_mock("--no-target", *ports)
            after = c.wait_for(_is("ATTITUDE"), 5.0)
    finally:
        first.stop()
        if second is not None:
            second.stop()
    ok = before is not None and after is not None and after.time_boot_ms < before.time_boot_ms
    return Row("mock restart (kill -9, new process on the same ports)",
               f"time_boot_ms {before.time_boot_ms} -> {after.time_boot_ms}: started over"
               if ok else "time_boot_ms did NOT start over")


def relay_hover_row(profile_name: str, profile: FaultProfile, hold_s: float,
                    seed: int = 1, blackout_s: float = 0.0) -> Row:
    """A pymavlink client hovering at 2 m in OFFBOARD with its link to the mock through the
    relay (faults in both directions); position error from the mock's ground truth."""
    listen = free_udp_ports(1)[0]
    streamer = None
    with tempfile.TemporaryDirectory() as tmp, \
            RelayThread(("127.0.0.1", listen), None, a_to_b=profile, b_to_a=profile,
                        seed=seed) as relay:
        truth = Path(tmp) / "truth.jsonl"
        mock = start_mock("--no-target", "--truth", str(truth),
                          "--onboard-remote", f"127.0.0.1:{relay.b_port}")
        t_climbed_ms = None
        try:
            streamer = _streamer(relay.a_port, listen, "--timeout", str(hold_s + 30))
            line = _wait_line(streamer, "streamer climbed", 30.0)
            if line:
                t_climbed_ms = int(line.split("time_boot_ms=")[1])
                if blackout_s > 0.0:  # 2 s into the hover, both directions
                    relay.blackout(2.0, blackout_s)
                st0 = relay.stats()["a_to_b"]["delivered"]
                t0 = time.monotonic()
                time.sleep(hold_s)
                rate = (relay.stats()["a_to_b"]["delivered"] - st0) / (time.monotonic() - t0)
        finally:
            _kill(streamer)
            _out, err = mock.stop()
        stats = relay.stats()["a_to_b"]
        states = _truth_states(truth)
    if t_climbed_ms is None:
        return Row(f"link: {profile_name} (pymavlink hover client)", "client never climbed",
                   failsafes=", ".join(_failsafe_events(err)) or "none")
    t0_s = t_climbed_ms / 1000.0 + 1.0  # settled
    t_kill_s = states[-1]["t_s"] if states else t0_s
    t1_s = t0_s + hold_s - 1.0
    rmse = _rmse(states, t0_s, min(t1_s, t_kill_s), lambda t: HOVER_SP_NED_M)
    fails = _failsafe_events(err)
    window = [s for s in states if t0_s <= s["t_s"] <= t1_s]
    modes = {s["mode"] for s in window}
    if modes == {"OFFBOARD"} and not fails:
        happened = "stayed in OFFBOARD, hovering"
    elif fails and window and window[-1]["mode"] != "OFFBOARD":
        happened = (f"failsafe ({', '.join(fails)}), vehicle held at z="
                    f"{window[-1]['p_ned_m'][2]:.2f} m; no re-entry into OFFBOARD by itself")
    else:
        happened = f"modes {sorted(modes)}"
    return Row(f"link: {profile_name} (pymavlink hover client)", happened, rmse,
               rate, ", ".join(fails) or "none",
               _short(stats, ("received", "lost", "blacked_out", "reordered", "duplicated")))


# ------------------------------------------------------------------ companion rows (hooks)
#: ``companion run`` as the companion rows run it (``--companion-cmd`` replaces it): it listens
#: where the mock (or the relay) sends and answers whoever sent a valid autopilot frame.
COMPANION_CMD: tuple[str, ...] = (
    sys.executable, "-m", "companion", "run", "--target", "udpin:{host}:{listen_port}",
    "--duration", "{duration_s}", "--log", "{log_dir}", "--quiet", "--json")


def companion_records_check(log_dir: Path) -> str:
    """Read the companion's tlog (pymavlink) and sidecar after a kill -9: what survived."""
    from pymavlink import mavutil

    tlogs, sidecars = sorted(log_dir.glob("*.tlog")), sorted(log_dir.glob("*.jsonl"))
    if len(tlogs) != 1 or len(sidecars) != 1:
        return f"RECORDS MISSING ({len(tlogs)} tlog, {len(sidecars)} sidecar)"
    n_tlog = 0
    log = mavutil.mavlink_connection(str(tlogs[0]), dialect="common")
    try:
        while log.recv_match() is not None:
            n_tlog += 1
    except Exception as exc:  # noqa: BLE001 - the report says what broke
        return f"tlog UNREADABLE after {n_tlog} records ({type(exc).__name__})"
    finally:
        log.close()
    lines = sidecars[0].read_text(encoding="utf-8").splitlines()
    bad = []
    for i, line in enumerate(lines):
        try:
            json.loads(line)
        except ValueError:
            bad.append(i)
    cut = "last line cut" if bad == [len(lines) - 1] else \
        "all lines whole" if not bad else f"{len(bad)} BAD LINES"
    return f"tlog {n_tlog} records read; sidecar {len(lines)} lines, {cut}"


def _format_cmd(template: Sequence[str], **values: Any) -> list[str]:
    return [part.format(**values) for part in template]


def companion_link_fault_row(companion_cmd: Sequence[str], profile_name: str,
                             profile: FaultProfile, duration_s: float = 20.0,
                             seed: int = 1) -> Row:
    """The companion flying against the mock (target on) through the fault relay.

    ``companion_cmd`` is the companion's command line with the placeholders of this module's
    docstring; the companion must fly ``duration_s`` s and exit by itself.  With ``--json`` on
    its command line (COMPANION_CMD has it) the row reports the companion's own account: its
    end reason, the tracking RMSE from the mock's ground truth (true vehicle against the true
    target + offset, tracking after settle_s, as ``companion demo``; companion.demo.truth_metrics)
    and the setpoints/s it sent while tracking.  Without a JSON summary: RMSE to reference (40)
    over the time the mock was in OFFBOARD, and what the relay delivered to the mock per second."""
    from companion.config import load_config
    from companion.demo import DEMO_CONFIG, truth_metrics

    listen = free_udp_ports(1)[0]
    summary: dict[str, Any] | None = None
    rmse: float | None = None
    with tempfile.TemporaryDirectory() as tmp, \
            RelayThread(("127.0.0.1", listen), None, a_to_b=profile, b_to_a=profile,
                        seed=seed) as relay:
        truth = Path(tmp) / "truth.jsonl"
        mock = start_mock("--truth", str(truth), "--onboard-remote", f"127.0.0.1:{relay.b_port}")
        cmd = _format_cmd(companion_cmd, listen_port=listen, mock_port=relay.a_port,
                          host="127.0.0.1", duration_s=duration_s, log_dir=tmp)
        t0 = time.monotonic()
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, env=_env(), check=False,
                                  cwd=str(ROOT), timeout=duration_s + 120)
            rc, tail = proc.returncode, (proc.stderr.strip().splitlines() or [""])[-1]
            try:
                summary = json.loads(proc.stdout.strip().splitlines()[-1])
            except (ValueError, IndexError):
                summary = None
        except subprocess.TimeoutExpired:
            rc, tail = None, "timed out"
        elapsed = time.monotonic() - t0
        _out, err = mock.stop()
        stats = relay.stats()["a_to_b"]
        states = _truth_states(truth)
        if summary is not None and summary.get("sidecar"):
            cfg = load_config(DEMO_CONFIG)
            rmse = truth_metrics(Path(summary["sidecar"]), truth, cfg.simulation.settle_s,
                                 cfg.flight.reference_offset_ned_m)["rmse_true_ep_m"]
    offb = [s for s in states if s["mode"] == "OFFBOARD"]
    t_offb = offb[-1]["t_s"] - offb[0]["t_s"] if offb else 0.0
    if summary is not None:
        rate = summary.get("setpoints_per_s")
        happened = (f"rc={rc}, {summary.get('reason')}; tracked "
                    f"{summary.get('tracking_s') or 0.0:.1f} s")
    else:
        rmse = _rmse(offb, offb[0]["t_s"], offb[-1]["t_s"], reference_ned_m) if offb else None
        rate = stats["delivered"] / elapsed
        happened = f"companion rc={rc}; {t_offb:.1f} s in OFFBOARD" + \
            (f"; {tail[:80]}" if tail else "")
    return Row(f"link: {profile_name} (companion)", happened, rmse, rate,
               ", ".join(_failsafe_events(err)) or "none",
               _short(stats, ("received", "lost", "blacked_out", "reordered", "duplicated")))


def companion_kill9_row(companion_cmd: Sequence[str], kill_after_s: float = 8.0,
                        records_check: Callable[[Path], str] | None = None) -> Row:
    """kill -9 of the companion ``kill_after_s`` after the mock entered OFFBOARD.

    ``records_check(log_dir)`` (optional) reads the companion's tlog and sidecar after the kill
    and returns a short text for the counts column (e.g. "tlog 812 records, sidecar 790")."""
    mock = start_mock()
    proc = None
    happened = "mock never entered OFFBOARD"
    with tempfile.TemporaryDirectory() as tmp:
        try:
            with Client(("127.0.0.1", mock.gcs_port), mock.gcs_remote) as gcs:
                cmd = _format_cmd(companion_cmd, listen_port=mock.onboard_remote,
                                  mock_port=mock.onboard_port, host="127.0.0.1",
                                  duration_s=kill_after_s + 60, log_dir=tmp)
                proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL, env=_env(), cwd=str(ROOT))
                if gcs.wait_for(lambda m: _is("HEARTBEAT")(m)
                                and m.custom_mode == custom_mode(MAIN_OFFBOARD), 60.0):
                    gcs.wait_for(lambda m: False, kill_after_s)
                    left, t_kill, t_left = kill_and_time_offboard_exit(gcs, proc)
                    happened = (f"left OFFBOARD {t_left - t_kill} ms after the kill"
                                if left is not None else "STAYED IN OFFBOARD")
        finally:
            _kill(proc)
            _out, err = mock.stop()
        counts = records_check(Path(tmp)) if records_check is not None else ""
    return Row("kill -9 of the companion in flight", happened,
               failsafes=", ".join(_failsafe_events(err)) or "none", counts=counts)


# ------------------------------------------------------------------ table
def format_table(rows: Sequence[Row]) -> str:
    head = ("fault", "what happened", "RMSE m", "setpoints/s", "failsafes", "counts")
    cells = [head] + [(r.fault, r.happened,
                       "" if r.rmse_m is None else f"{r.rmse_m:.3f}",
                       "" if r.setpoints_per_s is None else f"{r.setpoints_per_s:.1f}",
                       r.failsafes, r.counts) for r in rows]
    lines = ["| " + " | ".join(c) + " |" for c in cells]
    lines.insert(1, "|" + "|".join("---" for _ in head) + "|")
    return "\n".join(lines)


LINK_PROFILES = ("none", "loss10", "loss30", "delay50", "reorder", "duplicate", "blackout2s")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="10 000 datagrams per port and 6 s hovers (about a minute)")
    ap.add_argument("--only", choices=("flood", "signing", "process", "link", "companion"),
                    action="append", help="run only these groups (repeatable)")
    ap.add_argument("--companion-cmd", help="companion command-line template (see docstring; "
                    "default: this interpreter's `companion run`, COMPANION_CMD)")
    args = ap.parse_args(argv)
    groups = set(args.only or ("flood", "signing", "process", "link", "companion"))
    n = 10_000 if args.quick else 100_000
    hold_s = 6.0 if args.quick else 10.0
    rows: list[Row] = []
    if "flood" in groups:
        rows += flood_rows(n)
    if "signing" in groups:
        rows += signing_rows()
    if "process" in groups:
        rows += [kill9_client_row(5), kill9_client_row(4), restart_row()]
    if "link" in groups:
        for name in LINK_PROFILES:
            if name == "blackout2s":  # 2 s into the hover, so the climb is not affected
                rows.append(relay_hover_row(name, FaultProfile(), hold_s, blackout_s=2.0))
            else:
                rows.append(relay_hover_row(name, PROFILES[name], hold_s))
    if "companion" in groups:
        template = shlex.split(args.companion_cmd) if args.companion_cmd else list(COMPANION_CMD)
        track_s = 8.0 if args.quick else 20.0
        for name in LINK_PROFILES:
            profile = PROFILES[name]
            if name == "blackout2s":  # PROFILES' 5..7 s is the companion's climb: black out
                profile = replace(profile, blackout_start_s=11.0)  # while it tracks instead
            rows.append(companion_link_fault_row(template, name, profile, track_s))
        rows.append(companion_kill9_row(template, records_check=companion_records_check))
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
