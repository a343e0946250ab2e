"""Section V side by side: event-triggered vs 1 kHz streaming, thrust held vs continuous,
the thrust-deviation term on and off, both signs of (34), nominal mass below and above truth.

    python benchmarks/paper_cases.py [--seeds 0 1 2 3 4] [--markdown]

Prints one row per variant (mean over seeds of rmse/max ||e_p|| over t >= 5 s, setpoints sent).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from companion.config import load_config, replace_section  # noqa: E402
from companion.sim.metrics import summarize  # noqa: E402
from companion.sim.runner import run  # noqa: E402

VARIANTS = {
    "event, thrust held (default)": {},
    "event, thrust held, paper rule only (no thrust term)": {"trigger": {"thrust_deviation_n": 0.0}},
    "event, continuous thrust (paper)": {"trigger": {"thrust": "continuous"}},
    "periodic 1 kHz, thrust held": {"trigger": {"transmit": "periodic", "periodic_hz": 1000.0}},
    "event, (34) Lyapunov sign": {"fuzzy": {"law": "lyapunov"}},
    "event, m_o = 0.61 kg (15 % above)": {"vehicle": {"nominal_mass_kg": 0.61}},
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    print("| case | variant | rmse_ep_m | max_ep_m | setpoints_sent | setpoints_per_s (t>=5) |")
    print("|---|---|---|---|---|---|")
    for case in (1, 2):
        base = load_config(ROOT / "configs" / f"paper_case{case}.toml")
        seeds = [0] if case == 1 else args.seeds  # Case 1 has no randomness
        for name, changes in VARIANTS.items():
            cfg = base
            for section, kv in changes.items():
                cfg = replace_section(cfg, section, **kv)
            rows = [summarize(run(cfg, seed=s), 5.0) for s in seeds]
            rm = np.mean([r["rmse_ep_m"] for r in rows])
            mx = np.mean([r["max_ep_m"] for r in rows])
            n = np.mean([r["setpoints_sent"] for r in rows])
            rate = np.mean([r["setpoints_per_s"] for r in rows])
            print(f"| {case} | {name} | {rm:.4f} | {mx:.4f} | {n:.0f} | {rate:.1f} |")


if __name__ == "__main__":
    main()
