"""benchmarks/link_error_budget.py: the ladder of links built from a profile, and its flights."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from link_error_budget import main, variant_tables, write_variant  # noqa: E402

from companion.linkemu.profile import load_profile, resolve_profile_path  # noqa: E402


def test_each_rung_takes_off_one_property_of_the_profile(tmp_path: Path) -> None:
    base = load_profile("sik57600_lossy")
    up, down = base.uplink, base.downlink
    assert up.jitter_ms > 0 and up.loss > 0 and base.downlink.burst_p_enter > 0  # the premise
    got = {}
    for row in ("ideal", "delay", "jitter", "loss"):
        path = write_variant(resolve_profile_path("sik57600_lossy"), row,
                             variant_tables(base, row), tmp_path)
        got[row] = load_profile(str(path))  # the file the flights use, through the real loader
    for row, p in got.items():
        assert p.link.capacity_bytes_s >= 100 * base.link.capacity_bytes_s, row
        assert p.link.autopilot_data_rate_bytes_s == 0.0, row
        assert p.radio_status == base.radio_status and p.link.duplex == base.link.duplex
    i, d, j, lo = got["ideal"].downlink, got["delay"].downlink, got["jitter"].downlink, \
        got["loss"].downlink
    assert (i.latency_ms, i.jitter_ms, i.loss, i.burst_loss_bad) == (0.0, 0.0, 0.0, 0.0)
    assert (d.latency_ms, d.jitter_ms, d.loss) == (down.latency_ms + down.jitter_ms / 2, 0.0, 0.0)
    assert got["delay"].uplink.latency_ms == up.latency_ms + up.jitter_ms / 2
    assert (j.latency_ms, j.jitter_ms, j.loss, j.burst_p_enter) == \
        (down.latency_ms, down.jitter_ms, 0.0, 0.0)
    assert lo == down and got["loss"].uplink == up  # only the capacity differs
    assert variant_tables(base, "profile") is None and variant_tables(base, "no_dist") is None


def test_a_tdm_profile_and_a_bad_config_are_refused_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--profile", "sik57600_tdm", "--rows", "ideal", "--seeds", "1"]) == 2
    assert "tdm" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(f'extends = "{ROOT / "configs" / "mock_case2_sik.toml"}"\n'
                   '[predictor]\nkind = "none"\n', encoding="utf-8")  # bridge_hz needs smith
    assert main(["--rows", "ideal", "--seeds", "1", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bridge_hz" in err and "Traceback" not in err
    assert main(["--rows", "ideal", "--seeds", "1", "--mock-config",
                 str(tmp_path / "no_such_mock.toml")]) == 2
    assert "no_such_mock" in capsys.readouterr().err


@pytest.mark.slow
def test_the_first_two_rungs_fly_with_the_delays_they_say(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--rows", "ideal", "delay", "--seeds", "1", "--duration", "7", "--jobs", "1",
                 "--keep", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    rows = {r["row"]: r for r in out["rows"]}
    assert out["config"].endswith("mock_case2_sik.toml")  # what the demo flies through SiK
    for r in rows.values():
        assert r["landed"] == 1, r["trips"]
        assert r["rmse_true_ref_m"] > 0.0 and r["rmse_true_follow_m"] > 0.0
        assert r["state_hz"] > 50.0  # no capacity limit: the plan's state above SiK's 14.9 Hz
    assert rows["ideal"]["uplink_mean_delay_ms"] < 2.0
    # sik57600: 10 ms + U(0, 80 ms) each way -> a fixed 50 ms, plus a datagram's air time
    for key in ("uplink_mean_delay_ms", "downlink_mean_delay_ms"):
        assert 50.0 <= rows["delay"][key] < 53.0
    assert (tmp_path / "ideal" / "1" / "budget.truth.jsonl").exists()


@pytest.mark.slow
def test_a_config_s_own_capacity_is_widened_only_on_the_wide_rungs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    own = tmp_path / "own_capacity.toml"  # as configs/px4_sitl_sik.toml states its radio
    own.write_text(f'extends = "{ROOT / "configs" / "mock_case2_sik.toml"}"\n'
                   "[link]\ncapacity_bytes_s = 5760.0\n", encoding="utf-8")
    assert main(["--rows", "ideal", "profile", "--seeds", "2", "--duration", "6", "--jobs", "2",
                 "--config", str(own), "--json"]) == 0
    rows = {r["row"]: r for r in json.loads(capsys.readouterr().out.strip().splitlines()[-1])["rows"]}
    assert rows["ideal"]["state_hz"] > 50.0 and rows["ideal"]["link_share"] < 0.05
    assert rows["profile"]["state_hz"] < 30.0 and rows["profile"]["link_share"] > 0.3  # 5760 B/s
