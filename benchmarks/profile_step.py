"""Where a closed-loop simulation spends its time, by pyinstrument (issue 8: profile before
optimizing), with l = 9 and l = 81 fuzzy rules.

    pip install pyinstrument && python benchmarks/profile_step.py [--duration 20] [--rules 9 81]

For each rule count: the share of the wall time in the controller step (and the fuzzy system
inside it), the plant and the reference, read from pyinstrument's call tree (self + children of
the named functions), then the top of the tree as pyinstrument prints it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.config import load_config, replace_section  # noqa: E402
from companion.sim.runner import run  # noqa: E402

# (label, file suffix, function name) of the frames whose inclusive time is reported; the
# observer (20) is not listed: the fused controller step integrates it inline (its cost is in
# the step's own time), so observer.py only builds the discretisation, once per dt
PARTS = (
    ("controller step", "companion/core/controller.py", "step"),
    ("  fuzzy basis + adaptive law", "companion/core/fuzzy.py", None),
    ("plant (sitl_mock/dynamics.py)", "sitl_mock/dynamics.py", None),
    ("reference (companion/sim/reference.py)", "companion/sim/reference.py", None),
)


def inclusive_s(frame, suffix: str, name: str | None) -> float:
    """Time of the outermost frames in ``suffix`` (and called ``name``), children included."""
    path = (frame.file_path or "").replace("\\", "/")
    if path.endswith(suffix) and (name is None or frame.function == name):
        return frame.time
    return sum(inclusive_s(c, suffix, name) for c in frame.children)


def main() -> int:
    try:
        from pyinstrument import Profiler
    except ImportError:
        print("pyinstrument is not installed: pip install pyinstrument", file=sys.stderr)
        return 2
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper_case2.toml"))
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--rules", type=int, nargs="+", default=[9, 81])
    args = ap.parse_args()
    base = load_config(args.config)
    for n_rules in args.rules:
        centers = tuple(-2.0 + 4.0 * k / (n_rules - 1) for k in range(n_rules))
        cfg = replace_section(base, "fuzzy", centers=centers)
        profiler = Profiler(interval=0.0002)
        profiler.start()
        run(cfg, seed=1, duration_s=args.duration)
        profiler.stop()
        session = profiler.last_session
        root = session.root_frame() if session is not None else None
        if root is None:
            print(f"l = {n_rules}: no samples")
            continue
        total = root.time
        print(f"l = {n_rules} rules, {args.duration:g} simulated s ({args.config}): "
              f"{total:.2f} s wall profiled")
        for label, suffix, name in PARTS:
            t = inclusive_s(root, suffix, name)
            print(f"  {label:<34} {t:6.3f} s  {100.0 * t / total:5.1f} %")
        text = profiler.output_text(unicode=False, color=False, show_all=False)
        lines = [ln for ln in text.splitlines() if ln.strip()]
        start = next((i + 1 for i, ln in enumerate(lines) if ln.startswith("Profile at")), 0)
        body = lines[start:]  # the call tree, without pyinstrument's banner
        print("\n".join("    " + ln for ln in body[:28]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
