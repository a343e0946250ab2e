"""`companion simulate` end to end, as a real process."""

import json
import subprocess
import sys


def _simulate(*args):
    proc = subprocess.run([sys.executable, "-m", "companion", "simulate", *args],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_json_has_the_promised_keys_and_figures_are_written(tmp_path):
    out = _simulate("--config", "configs/paper_case2.toml", "--duration", "6", "--json",
                    "--out", str(tmp_path))
    for key in ("rmse_ep_m", "max_ep_m", "final_ep_m", "setpoints_sent", "setpoints_per_s",
                "sent_by_cause", "interval_s", "diverged", "wall_s"):
        assert key in out
    assert set(out["interval_s"]) >= {"min", "median", "max"}
    assert out["diverged"] is False
    assert sum(out["sent_by_cause"].values()) == out["setpoints_sent"]
    names = {p.name for p in tmp_path.iterdir()}
    assert {"fig_path_3d.png", "fig_ep.png", "fig_thrust.png", "fig_omega.png",
            "fig_theta_norm.png", "fig_disturbance.png", "fig_intervals.png",
            "timeseries.csv", "transmissions.csv"} <= names
    rows = (tmp_path / "transmissions.csv").read_text().splitlines()
    assert len(rows) == out["setpoints_sent"] + 1


def test_periodic_and_reference_report_options(tmp_path):
    per = _simulate("--config", "configs/paper_case1.toml", "--duration", "2", "--json",
                    "--transmit", "periodic", "--periodic-hz", "50")
    assert per["sent_by_cause"]["periodic"] == 100
    rep = _simulate("--config", "configs/paper_case2.toml", "--duration", "2", "--json",
                    "--ref-rate", "20", "--ref-noise", "0.005", "--seed", "3")
    assert rep["diverged"] is False
