"""Run the benchmarks and write benchmarks/RESULTS.md from their output (nothing hand-typed).

    python benchmarks/results.py [--quick]

Each benchmark runs as its own process, one after the other, on this machine; its command and
its output are copied verbatim.  Ratios measured side by side in one run are what count on a
shared machine: read absolute times with that in mind.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_core import machine  # noqa: E402  (one description of the machine for all figures)

# compare.py --link: the rows (each companion row flies the demo's config for that link);
# the fast periodic stream only where it can fit (WiFi)
LINK_METHODS = "event,periodic_20,periodic_50,position_20"

BENCHMARKS = [
    ("Controller step and simulation speed (issue 2, issue 8: l = 9, 27, 81 rules)",
     ["benchmarks/bench_core.py", "--rules", "9", "27", "81"], []),
    ("Profile of a closed-loop simulation by pyinstrument, l = 9 and 81 rules (issue 8)",
     ["benchmarks/profile_step.py"], []),
    ("Section V side by side (issue 2)", ["benchmarks/paper_cases.py"], ["--seeds", "0", "1"]),
    ("Reference conditioning, 20 Hz reports with 5 mm noise (issue 5)",
     ["benchmarks/reference_conditioning.py"], ["--seeds", "0", "1"]),
    ("Telemetry-to-setpoint latency over loopback UDP (issue 4)",
     ["benchmarks/bench_latency.py", "--duration", "10", "--speed", "1"], []),
    ("Link-budget scan vs pymavlink's full parse (issue 6)",
     ["benchmarks/bench_linkbudget.py"], []),
    ("Mock speed factor (issue 3)", ["benchmarks/bench_mock_speed.py", "--speed", "10"], []),
    ("Highest mock --speed at which the closed loop over UDP matches in-process (issue 8)",
     ["benchmarks/bench_speed_match.py"], ["--seeds", "3"]),
    ("The link profile: y x K_1 x smoother grid behind configs/mock_case2_lowrate.toml (issue 8)",
     ["benchmarks/link_profile.py"], ["--seeds", "3"]),
    ("Event-triggered companion vs periodic and position streaming (issue 8)",
     ["benchmarks/compare.py"], []),
    ("Event-triggered companion vs periodic and position streaming over a SiK 57600 radio: "
     "compare.py --link sik57600 (issue 13)",
     ["benchmarks/compare.py", "--link", "sik57600", "--duration", "12", "--speed", "1",
      "--methods", LINK_METHODS], []),
    ("Event-triggered companion vs periodic and position streaming over WiFi: "
     "compare.py --link wifi (issue 13)",
     ["benchmarks/compare.py", "--link", "wifi", "--duration", "12", "--speed", "1",
      "--methods", LINK_METHODS + ",periodic_250"], []),
    ("Across a delay in process, and companion demo through each link profile: "
     "benchmarks/link_delay.py (issue 13)",
     ["benchmarks/link_delay.py"], ["--seeds", "0", "1"]),
    ("Where the tracking error goes through sik57600, one link property at a time: "
     "benchmarks/link_error_budget.py (issue 13)",
     ["benchmarks/link_error_budget.py", "--seeds", "1", "2", "3", "4", "5", "6"],
     ["--seeds", "1", "2"]),
    ("The sik57600 profile's drawn waits beside SiK's TDM schedule (tdm.c) in the emulator: "
     "benchmarks/sik_tdm_wait.py (issue 13)",
     ["benchmarks/sik_tdm_wait.py"], []),
    ("Event-triggered companion vs position streaming on PX4 SITL over a SiK 57600 radio: "
     "compare.py --autopilot px4 --link sik57600 (issue 13)",
     ["benchmarks/compare.py", "--autopilot", "px4", "--link", "sik57600", "--duration", "20",
      "--speed", "1", "--methods", "event,position_20"], []),
    ("Event-triggered companion vs periodic and position streaming on PX4 SITL (issue 12)",
     ["benchmarks/compare.py", "--autopilot", "px4", "--duration", "20", "--speed", "1"], []),
    ("One flight config on the PX4-like mock and on PX4 SITL (issue 12)",
     ["benchmarks/mock_vs_px4.py", "--duration", "20", "--speed", "1", "--runs", "2"], []),
    ("200-run sweep: local processes vs Dask LocalCluster with 1 and 2 workers (issue 8)",
     ["benchmarks/bench_sweep.py"], []),
]


def replace_sections(text: str, sections: dict[str, list[str]]) -> str:
    """``text`` with each "## title" section replaced by the new one (appended if absent)."""
    out: list[str] = []
    done: set[str] = set()
    skipping = False
    for line in text.splitlines():
        if line.startswith("## "):
            title = line[3:]
            skipping = title in sections
            if skipping:
                out += sections[title]
                done.add(title)
                continue
        if not skipping:
            out.append(line)
    for title, sec in sections.items():
        if title not in done:
            out += ([""] if out and out[-1] else []) + sec
    return "\n".join(out) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer seeds where a script takes them")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "RESULTS.md")
    ap.add_argument("--only", help="run only the benchmarks whose command contains this, and "
                                   "replace their sections of --out in place (others kept)")
    args = ap.parse_args()
    parts = ["# Benchmark results", "",
             f"Written by `python benchmarks/results.py` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
             f"Machine: {machine()}.", "",
             "Every block below is the verbatim output of the command above it.", ""]
    failed = 0
    sections: dict[str, list[str]] = {}
    for title, cmd, quick in BENCHMARKS:
        if args.only and args.only not in " ".join(cmd):
            continue
        script = ROOT / cmd[0]
        if not script.exists():
            sections[title] = [f"## {title}", "", f"`{' '.join(cmd)}`: not present in this checkout.", ""]
            continue
        argv = [sys.executable, *cmd] + (quick if args.quick else [])
        shown = "python " + " ".join(argv[1:])
        print(f"running: {shown}", file=sys.stderr, flush=True)
        t0 = time.monotonic()
        proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=1800)
        wall = time.monotonic() - t0
        out = proc.stdout.strip() or proc.stderr.strip()
        status = "" if proc.returncode == 0 else f" (exit code {proc.returncode})"
        failed += proc.returncode != 0
        sections[title] = [f"## {title}", "", f"`{shown}` ({wall:.0f} s wall{status})", "",
                           "```", out, "```", ""]
    if args.only and args.out.exists():
        text = replace_sections(args.out.read_text(encoding="utf-8"), sections)
    else:
        text = "\n".join(parts + [line for sec in sections.values() for line in sec])
    args.out.write_text(text, encoding="utf-8")
    print(args.out)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
