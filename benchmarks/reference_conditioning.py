"""Issue 5's table: Case 2 flight config, reference as 20 Hz reports with 5 mm noise, five seeds,
the paper's plain observer on the raw held reports beside the conditioned reference.

    python benchmarks/reference_conditioning.py [--seeds 0 1 2 3 4] [--rate 20] [--noise 0.005]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.config import load_config, replace_section  # noqa: E402
from companion.sim.metrics import summarize  # noqa: E402
from companion.sim.reference import ReportSettings  # noqa: E402
from companion.sim.runner import run  # noqa: E402

VARIANTS = {
    "paper observer (20) on raw held reports": {
        "conditioning": {"kind": "none", "velocity_source": "observer"},
        "vehicle": {"rate_loop_tau_s": 0.0}},
    "Kalman + smoother, no rate lead": {"vehicle": {"rate_loop_tau_s": 0.0}},
    "Kalman + smoother + rate lead (flight default)": {},
    "ideal continuous reference, flight default": "ideal",
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=str(ROOT / "configs" / "mock_case2.toml"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--rate", type=float, default=20.0)
    ap.add_argument("--noise", type=float, default=0.005)
    args = ap.parse_args()
    base = load_config(args.config)
    print(f"config {args.config}; reports {args.rate:g} Hz, noise {args.noise * 1000:g} mm")
    print("| variant | seed | rmse_ep_m | max_ep_m | setpoints_per_s | sent_by_cause |")
    print("|---|---|---|---|---|---|")
    for name, changes in VARIANTS.items():
        cfg = base
        reports = ReportSettings(args.rate, args.noise)
        if changes == "ideal":
            reports = ReportSettings()
        else:
            for section, kv in changes.items():
                cfg = replace_section(cfg, section, **kv)
        for seed in args.seeds:
            s = summarize(run(cfg, reports, seed=seed), cfg.simulation.settle_s)
            print(f"| {name} | {seed} | {s['rmse_ep_m']:.4f} | {s['max_ep_m']:.4f} | "
                  f"{s['setpoints_per_s']:.1f} | {s['sent_by_cause']} |", flush=True)


if __name__ == "__main__":
    main()
