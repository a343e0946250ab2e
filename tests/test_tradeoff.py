"""The trade-off sweep: grid parsing, local processes, and a Dask LocalCluster give one result."""

import math

import pytest

from companion.config import ConfigError
from companion.tradeoff import aggregate, build_specs, parse_grid, sweep, sweep_dask


def test_grid_parsing_refuses_unknown_keys_and_bad_syntax():
    assert parse_grid(["y=0.3,1.3", "theta_scale=0,1"]) == {"y": ["0.3", "1.3"],
                                                            "theta_scale": ["0", "1"]}
    with pytest.raises(ConfigError, match="unknown key"):
        parse_grid(["gain=1"])
    with pytest.raises(ConfigError, match="KEY=V1"):
        parse_grid(["y"])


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
