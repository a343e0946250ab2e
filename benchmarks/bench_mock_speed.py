"""How much faster than real time the mock runs, with its default telemetry.

Two measurements, printed as achieved speed factors (simulated seconds per wall second):

1. in-process: the sans-I/O autopilot alone (physics at 1 kHz, cascade, all telemetry encoded),
   advanced as fast as it goes -- the ceiling;
2. a real ``sitl-mock --speed N --duration D`` process on free ports, with a listener draining
   the onboard link (so every datagram is really sent and received): wall time from its ready
   line to its exit, and the simulated time span covered by the ATTITUDE stream received.

    PYTHONPATH=. python benchmarks/bench_mock_speed.py --speed 10 --duration 30
"""

from __future__ import annotations

import argparse
import socket
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl_mock.autopilot import Autopilot
from sitl_mock.codec import Decoder
from sitl_mock.config import default_config
from sitl_mock.launch import start_mock


def in_process(sim_s: float) -> float:
    ap = Autopilot(default_config())
    t0 = time.perf_counter()
    while ap.t_s < sim_s:
        ap.advance(ap.t_s + 0.01)
        ap.data_to_send()
        ap.truth_to_write()
    return sim_s / (time.perf_counter() - t0)


def with_process(speed: float, duration_s: float, max_catch_up_s: float = 0.02
                 ) -> tuple[float, float, int]:
    mock = start_mock("--speed", str(speed), "--duration", str(duration_s),
                      "--max-catch-up", str(max_catch_up_s))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", mock.onboard_remote))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    sock.settimeout(0.2)
    stats = {"n": 0, "first_ms": None, "last_ms": None}
    done = threading.Event()

    def drain() -> None:
        dec = Decoder()
        while not done.is_set():
            try:
                data, _ = sock.recvfrom(65535)
            except TimeoutError:
                continue
            for m in dec.decode_datagram(data):
                stats["n"] += 1
                if m.get_type() == "ATTITUDE":
                    stats["first_ms"] = stats["first_ms"] or m.time_boot_ms
                    stats["last_ms"] = m.time_boot_ms

    thread = threading.Thread(target=drain, daemon=True)
    thread.start()
    t0 = time.monotonic()
    mock.proc.wait(timeout=duration_s / speed * 10 + 60)
    wall = time.monotonic() - t0
    done.set()
    thread.join()
    sock.close()
    mock.stop()
    span_s = ((stats["last_ms"] or 0) - (stats["first_ms"] or 0)) / 1000.0
    return duration_s / wall, span_s / wall if wall > 0 else 0.0, stats["n"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=10.0)
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds")
    args = ap.parse_args()
    print(f"in-process autopilot: {in_process(10.0):.1f}x real time (ceiling)")
    ok = True
    # the pure wall clock measures what the mock can sustain; the default caps the catch-up
    # after a host stall (the simulation slows down instead), which costs speed on a busy host
    for cap, label in ((0.0, "wall clock (--max-catch-up 0)"), (0.02, "default --max-catch-up 0.02")):
        factor, stream_factor, n = with_process(args.speed, args.duration, cap)
        sustained = factor >= 0.95 * args.speed
        print(f"sitl-mock --speed {args.speed:g}, {label}: achieved {factor:.2f}x real time "
              f"(telemetry span {stream_factor:.2f}x), {n} messages received "
              f"({n / (args.duration / factor):.0f}/s wall): "
              f"{'sustained' if sustained else 'NOT sustained'}")
        if cap == 0.0:
            ok = sustained
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
