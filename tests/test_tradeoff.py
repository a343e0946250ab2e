"""The trade-off sweep: grid parsing, local processes, and a Dask LocalCluster give one result."""

import math
import socket

import numpy as np
import pytest

from companion.config import ConfigError
from companion.tradeoff import (
    GRID_KEYS,
    RunSpec,
    SweepError,
    aggregate,
    build_specs,
    format_table,
    json_safe,
    lost_target,
    parse_grid,
    reference_spread_m,
    run_point,
    sweep,
    sweep_dask,
)


def test_grid_parsing_refuses_unknown_keys_and_bad_syntax():
    assert parse_grid(["y=0.3,1.3", "theta_scale=0,1"]) == {"y": ["0.3", "1.3"],
                                                            "theta_scale": ["0", "1"]}
    with pytest.raises(ConfigError, match="unknown key"):
        parse_grid(["gain=1"])
    with pytest.raises(ConfigError, match="KEY=V1"):
        parse_grid(["y"])


@pytest.mark.parametrize("item, says", [
    ("y=abc", r"--grid y: expected a number > 0 .*got 'abc'"),
    ("y=-1", r"--grid y: expected a number > 0"),
    ("y=nan", r"--grid y: expected a number > 0"),
    ("y=1,,2", r"--grid y: expected a number > 0 .*got ''"),
    ("theta_scale=-0.5", r"--grid theta_scale: expected a number >= 0"),
    ("max_silence_s=2", r"--grid max_silence_s: expected a number in \(0, 1\)"),
    ("ref_rate=fast", r"--grid ref_rate: expected a number >= 0"),
    ("conditioning=ekf", r"--grid conditioning: expected one of none, kalman, got 'ekf'"),
])
def test_a_bad_grid_value_names_its_key_and_what_it_expects(item, says):
    with pytest.raises(ConfigError, match=says):
        parse_grid([item])


def test_a_grid_key_given_twice_is_refused():
    with pytest.raises(ConfigError, match="y: given twice"):
        parse_grid(["y=1", "y=2"])


def test_every_grid_key_accepts_a_sensible_value():
    ok = {k: ("kalman" if k == "conditioning" else "0.5") for k in GRID_KEYS}
    assert parse_grid([f"{k}={v}" for k, v in ok.items()]) == {k: [v] for k, v in ok.items()}


@pytest.mark.parametrize("rmse, peak, spread, lost", [
    (0.04, 0.06, 1.06, False),   # tracking (the paper's y on Case 2)
    (0.40, 0.90, 1.06, False),   # poor, still following (periodic 15 Hz)
    (0.61, 1.12, 1.06, True),    # periodic 20 Hz: RMSE above half the reference's spread
    (1.12, 2.00, 1.06, True),    # the run: no better than parking at the centre
    (0.30, 2.50, 1.06, True),    # one excursion beyond twice the spread
    (0.30, 0.40, 0.00, True),    # a still target: the 0.5 m floor makes the bar 0.25 m
    (0.10, 0.40, 0.00, False),
    (None, None, 1.06, True),    # no finite error at all
    (math.inf, 1.0, 1.06, True),
])
def test_lost_target_is_judged_against_the_reference_spread(rmse, peak, spread, lost):
    assert lost_target(rmse, peak, spread) is lost


def test_reference_spread_is_the_rms_distance_from_the_patterns_centre():
    t = np.linspace(0.0, 2 * math.pi, 2001)
    circle = np.column_stack([np.sin(t), np.cos(t), np.full_like(t, 2.0)])
    assert reference_spread_m(t, circle, 0.0) == pytest.approx(1.0, rel=1e-3)
    assert reference_spread_m(t, np.zeros((t.size, 3)), 0.0) == 0.0


def test_a_run_that_lost_the_target_counts_as_diverged(tmp_path):
    """Periodic streaming at 10 Hz on Case 2 does not blow up (the simulator's own stop) but
    ends far off the target: before the lost-target rule it was 'diverged: False'."""
    cfg = _short_config(tmp_path, 8.0)
    row = run_point(RunSpec(str(cfg), (("periodic_hz", 10.0),), 0, 20.0, 0.005, "periodic_10"))
    assert row["rmse_ep_m"] > 0.6  # what it is: lost (the reference spread is 1.06 m)
    assert row["lost_target"] and row["diverged"]
    good = run_point(RunSpec(str(cfg), (("y", "1.3"),), 0, 20.0, 0.005, "event"))
    assert good["rmse_ep_m"] < 0.2 and not good["lost_target"] and not good["diverged"]
    pts = aggregate([row, good])
    lost = next(p for p in pts if p["label"] == "periodic_10")
    assert lost["diverged_runs"] == 1 and math.isnan(lost["rmse_ep_m"])
    assert lost["rmse_all_runs_m"] == pytest.approx(row["rmse_ep_m"])


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_dask_without_a_scheduler_is_a_one_line_sweep_error(tmp_path):
    pytest.importorskip("distributed")
    specs = build_specs(str(_short_config(tmp_path, 6.0)), {"y": ["1.3"]}, 1, 0.0, 0.0)[:1]
    with pytest.raises(SweepError, match=r"no Dask scheduler reached") as info:
        sweep_dask(specs, f"tcp://127.0.0.1:{_free_port()}", timeout_s=1.0)
    assert "\n" not in str(info.value)
    with pytest.raises(SweepError, match="missing port"):
        sweep_dask(specs, "localhost", timeout_s=1.0)
    with pytest.raises(ConfigError, match="empty scheduler address"):
        sweep_dask(specs, " ", timeout_s=1.0)


def test_results_table_has_one_aligned_row_per_point():
    pts = [
        {"label": "periodic_50", "periodic_hz": "50.0", "ref_rate": "20.0", "ref_noise": "0.005",
         "runs": 3, "diverged_runs": 0, "rmse_ep_m": 0.3668, "setpoints_per_s": 50.07},
        {"label": "event", "y": "10", "ref_rate": "20.0", "ref_noise": "0.005", "runs": 3,
         "diverged_runs": 1, "rmse_ep_m": 0.0353, "setpoints_per_s": 870.3},
        {"label": "event", "y": "1.3", "ref_rate": "20.0", "ref_noise": "0.005", "runs": 3,
         "diverged_runs": 0, "rmse_ep_m": 0.0445, "setpoints_per_s": 649.0},
        {"label": "periodic_10", "periodic_hz": "10.0", "ref_rate": "20.0", "ref_noise": "0.005",
         "runs": 3, "diverged_runs": 3, "rmse_ep_m": math.nan, "setpoints_per_s": math.nan},
    ]
    lines = format_table(pts).splitlines()
    assert lines[0].split() == ["method", "y", "ref_rate", "ref_noise", "runs", "lost",
                                "rmse_ep_m", "setpoints/s"]
    rows = [line.split() for line in lines[2:]]
    # event points by y (numerically: 1.3 before 10), then the baselines by rate
    assert rows == [["event", "1.3", "20.0", "0.005", "3", "0", "0.0445", "649.0"],
                    ["event", "10", "20.0", "0.005", "3", "1", "0.0353", "870.3"],
                    ["periodic", "10", "Hz", "-", "20.0", "0.005", "3", "3", "-", "-"],
                    ["periodic", "50", "Hz", "-", "20.0", "0.005", "3", "0", "0.3668", "50.1"]]
    assert len({len(line) for line in lines[:2]}) == 1  # header and rule line up


def _short_config(tmp_path, duration_s):
    src = open("configs/paper_case2.toml").read().replace("duration_s = 20.0",
                                                           f"duration_s = {duration_s}")
    cfg = tmp_path / "short.toml"
    cfg.write_text(src)
    return cfg


def _short_specs(tmp_path):
    src = open("configs/paper_case2.toml").read().replace("duration_s = 20.0", "duration_s = 6.0")
    cfg = tmp_path / "short.toml"
    cfg.write_text(src)
    specs = build_specs(str(cfg), {"y": ["1.3", "30"]}, 2, 0.0, 0.0)
    return [s for s in specs if s.label in ("event", "periodic_50")]


def test_local_sweep_and_aggregate(tmp_path):
    specs = _short_specs(tmp_path)
    rows = sweep(specs, workers=2)
    assert len(rows) == len(specs) == 6
    pts = aggregate(rows)
    ev = {p["y"]: p for p in pts if p["label"] == "event"}
    # a larger y is a smaller threshold: more setpoints
    assert ev["30"]["setpoints_per_s"] > ev["1.3"]["setpoints_per_s"]
    assert all(math.isfinite(p["rmse_ep_m"]) for p in pts)


def test_dask_local_cluster_gives_the_same_results_as_local_processes(tmp_path):
    distributed = pytest.importorskip("distributed")
    specs = _short_specs(tmp_path)
    local = sweep(specs, workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = sweep_dask(specs, cluster)
    assert remote == local


def test_gain_scales_multiply_the_configs_position_gains():
    from companion.config import load_config
    from companion.tradeoff import _apply

    base = load_config("configs/mock_case2.toml")
    cfg = _apply(base, (("k1_scale", "0.5"), ("k2_scale", "2")))
    assert cfg.gains.k1_1_s == tuple(0.5 * k for k in base.gains.k1_1_s)
    assert cfg.gains.k2_kg_s == tuple(2.0 * k for k in base.gains.k2_kg_s)
    assert cfg.gains.k_r == base.gains.k_r and cfg.trigger == base.trigger


def test_points_as_json_have_no_nan():
    import json

    pts = [{"label": "periodic_10", "runs": 3, "diverged_runs": 3, "rmse_ep_m": math.nan,
            "setpoints_per_s": math.nan, "rmse_all_runs_m": 1.9}]
    text = json.dumps(json_safe(pts), allow_nan=False)
    assert json.loads(text) == [{"label": "periodic_10", "runs": 3, "diverged_runs": 3,
                                 "rmse_ep_m": None, "setpoints_per_s": None, "rmse_all_runs_m": 1.9}]
