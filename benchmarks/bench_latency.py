"""Latency from receiving the state datagram that causes a trigger to sending its setpoint.

    python benchmarks/bench_latency.py [--duration 10] [--speed 1] [--runs 1] [--transport udp|serial|tcp]

Flies the built-in mock (a real ``sitl-mock`` process, loopback UDP) with the code of
``companion run`` (``companion.demo.run_demo``) and reads what the app measured per setpoint:
``time.perf_counter()`` when the datagram left the UDP endpoint's queue (stamped on arrival by
the reader task) to the return of ``sendto`` of the SET_ATTITUDE_TARGET it caused.  In between:
MAVLink decode, session, flight core (reference conditioner + controller step + trigger rule),
encode.  The sidecar records are written after the send, so they are not in the figure.
Printed: median, p99 and max in microseconds, for trigger-caused setpoints (rule (36)) and for
every controller-caused setpoint (trigger, thrust, keep-alive, initial).

``--transport serial`` / ``tcp`` fly the mock over a pseudo-terminal pair / TCP instead.  The figures
are then not comparable one to one: a byte stream hands over everything that queued up in one
read, so a backlog (a stalled host) is decoded as one batch and inside the figure, while over UDP
the backlog waits in the kernel, outside it (``state_samples_skipped`` counts the samples of such
batches that were too old to control on).
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.demo import run_demo


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="tracking seconds per run")
    ap.add_argument("--speed", type=float, default=1.0, help="mock speed factor")
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--transport", choices=("udp", "serial", "tcp"), default="udp",
                    help="the mock's onboard link")
    args = ap.parse_args()
    print(f"python {platform.python_version()} on {platform.machine()}, link {args.transport}, "
          f"mock speed {args.speed:g}, {args.duration:g} s of tracking x {args.runs}")
    for run in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            summary, ok = run_demo(args.duration, args.speed, Path(tmp), verbose=False,
                                   seed=run + 1, transport=args.transport)
        for key, label in (("latency_us", "trigger"), ("latency_all_us", "all controller causes")):
            lat = summary[key]
            if not lat["n"]:
                print(f"run {run}: {label}: no samples")
                continue
            print(f"run {run}: {label:22s} n={lat['n']:5d}  median {lat['median']:7.0f} us  "
                  f"p99 {lat['p99']:7.0f} us  max {lat['max']:7.0f} us")
        print(f"run {run}: landed={summary['landed']} failsafes={summary['offboard_failsafes']} "
              f"setpoints/s={summary['setpoints_per_s']} "
              f"state_samples_skipped={summary['state_samples_skipped']}")
        if not ok:
            print(f"run {run}: flight did not end as planned: {summary.get('reason')}")
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
