"""`companion tradeoff` as a user meets it: bad input is one line, the results are on stdout."""

import csv
import math
import socket
import subprocess
import sys

import pytest

from companion.tradeoff import BASELINE_HZ, GRID_KEYS


def _tradeoff(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "companion", "tradeoff", *args],
                          capture_output=True, text=True, timeout=timeout)


def _short_config(tmp_path, duration_s=6.0):
    src = open("configs/paper_case2.toml").read().replace(
        "duration_s = 20.0", f"duration_s = {duration_s}").replace("dt_s = 0.001", "dt_s = 0.002")
    cfg = tmp_path / "short.toml"
    cfg.write_text(src)
    return str(cfg)


def _one_line_error(proc):
    lines = [x for x in proc.stderr.splitlines() if x.strip()]
    assert "Traceback" not in proc.stderr
    assert len(lines) == 1, proc.stderr
    return lines[0]


def test_help_lists_every_grid_key():
    proc = _tradeoff("--help")
    assert proc.returncode == 0
    missing = [k for k in GRID_KEYS if f"  {k} " not in proc.stdout]
    assert not missing, missing


def test_a_bad_grid_value_is_one_line_naming_the_key(tmp_path):
    proc = _tradeoff("--config", _short_config(tmp_path), "--grid", "y=abc", "--out",
                     str(tmp_path / "out"))
    assert proc.returncode == 2
    line = _one_line_error(proc)
    assert "--grid y:" in line and "a number > 0" in line and "'abc'" in line
    assert not (tmp_path / "out").exists()  # refused before anything ran


def test_dask_with_no_scheduler_is_one_line_not_a_traceback(tmp_path):
    pytest.importorskip("distributed")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # nothing listens there once closed
    proc = _tradeoff("--config", _short_config(tmp_path), "--grid", "y=1.3", "--seeds", "1",
                     "--dask", f"tcp://127.0.0.1:{port}", "--dask-timeout", "1",
                     "--out", str(tmp_path / "out"))
    assert proc.returncode == 1
    line = _one_line_error(proc)
    assert f"--dask tcp://127.0.0.1:{port}: no Dask scheduler reached" in line


def test_the_results_table_is_printed_and_matches_the_points_file(tmp_path):
    out = tmp_path / "out"
    proc = _tradeoff("--config", _short_config(tmp_path), "--grid", "y=1.3,10", "--seeds", "1",
                     "--workers", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    head = next(i for i, x in enumerate(lines) if x.startswith("method"))
    assert lines[head].split()[-2:] == ["rmse_ep_m", "setpoints/s"]
    rows = lines[head + 2: head + 2 + 2 + len(BASELINE_HZ)]
    assert [r.split()[0] for r in rows] == ["event"] * 2 + ["periodic"] * len(BASELINE_HZ)
    with open(out / "tradeoff_points.csv", newline="") as fh:
        points = {(p["label"], p.get("y", "")): p for p in csv.DictReader(fh)}
    for r in rows[:2]:
        cells = r.split()
        p = points[("event", cells[1])]
        assert float(cells[-2]) == pytest.approx(float(p["rmse_ep_m"]), abs=6e-5)
        assert float(cells[-1]) == pytest.approx(float(p["setpoints_per_s"]), abs=0.06)
        assert math.isfinite(float(cells[-2]))
    assert any(x.startswith("wrote ") and x.endswith("tradeoff.png") for x in lines)
