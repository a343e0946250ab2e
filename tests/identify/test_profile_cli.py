"""The profile a flight config extends, and `companion identify FLIGHT.tlog` on the command line."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest

from companion.cli import main
from companion.config import load_config
from companion.identify.analyze import AnalysisOptions, analyze
from companion.identify.flightdata import read_flight
from companion.identify.profile import profile_text
from tests.identify.conftest import ROOT
from tests.identify.synth import write_synthetic_tlog


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("prof") / "flight-1.tlog"
    write_synthetic_tlog(path, delay_s=0.045, tau_s=0.06, speed=2.0, hover=0.5)
    return path


def _flight_config_extending(profile: Path, tmp: Path) -> Path:
    """mock_case2.toml as a flight config that extends the profile: the profile's keys left out."""
    text = (ROOT / "configs" / "mock_case2.toml").read_text(encoding="utf-8")
    for key in ("rate_loop_tau_s", "thrust_max_n"):
        text = re.sub(rf"^{key} = .*$", "", text, flags=re.M)
    cfg = tmp / "flight.toml"
    cfg.write_text(f'extends = "{profile.name}"\n' + text, encoding="utf-8")
    return cfg


def test_profile_is_toml_a_flight_config_extends(flight: Path, tmp_path: Path) -> None:
    result = analyze(read_flight(flight), AnalysisOptions(nominal_mass_kg=0.45))
    text = profile_text(result, "companion identify X --out p.toml", str(flight),
                        "configs/identify_mock.toml", "p.toml")
    data = tomllib.loads(text)
    assert set(data) == {"vehicle", "limits"}
    v = data["vehicle"]
    assert v["rate_delay_s"] == pytest.approx(result["rate_delay_s"], rel=1e-3)
    assert v["rate_loop_tau_s"] == pytest.approx(0.06, rel=0.06)
    assert v["hover_thrust_norm"] == pytest.approx(0.5, rel=0.01)
    assert v["thrust_max_n"] == pytest.approx(0.45 * 9.81 / 0.5, rel=0.01)
    assert data["limits"]["thrust_max_n"] == v["thrust_max_n"]
    # every value has a comment with its unit (or "normalized") and the flight it comes from
    for line in text.splitlines():
        if re.match(r"^[a-z_]+ = ", line):
            assert "#" in line and "flight-1.tlog" in line, line
            assert re.search(r"# (s|N|normalized)\b", line), line
    assert text.startswith("# Vehicle profile identified by `companion identify`")
    assert "companion identify X --out p.toml" in text
    profile = tmp_path / "p.toml"
    profile.write_text(text, encoding="utf-8")
    cfg = load_config(_flight_config_extending(profile, tmp_path))
    assert cfg.vehicle.rate_loop_tau_s == v["rate_loop_tau_s"]
    assert cfg.vehicle.rate_delay_s == v["rate_delay_s"]
    assert cfg.vehicle.hover_thrust_norm == v["hover_thrust_norm"]
    assert cfg.vehicle.thrust_max_n == v["thrust_max_n"]
    assert cfg.gains.k1_1_s == (8.0, 9.0, 9.0)  # the rest is the flight config's


def test_no_profile_from_a_result_that_lacks_a_value(flight: Path) -> None:
    result = analyze(read_flight(flight))  # no nominal mass: no thrust scale
    with pytest.raises(ValueError, match="thrust_scale_n"):
        profile_text(result, "c", str(flight), None)


def test_cli_identifies_a_recorded_flight_and_writes_the_profile(
        flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "prof.toml"
    rc = main(["identify", str(flight), "--config", str(ROOT / "configs" / "identify_mock.toml"),
               "--out", str(out), "--json"])
    r = json.loads(capsys.readouterr().out)
    assert rc == 0 and r["profile"] == str(out)
    for key in ("rate_delay_s", "rate_tau_s", "hover_thrust_norm", "thrust_scale_n"):
        assert isinstance(r[key], float), key
    assert {"roll", "pitch", "yaw"} <= set(r["axes"])
    for axis in r["axes"].values():
        assert {"delay_s", "tau_s", "r2", "nrmse", "n_samples", "input_energy"} <= set(axis)
    assert r["rate_tau_s"] == pytest.approx(0.06, rel=0.06)
    assert "Command: companion identify" in out.read_text(encoding="utf-8")


def test_cli_without_a_nominal_mass_says_what_is_missing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    flight = tmp_path / "f.tlog"  # no sidecar next to it: no config to take m_o from
    write_synthetic_tlog(flight, delay_s=0.02, tau_s=0.03, duration_s=20.0)
    rc = main(["identify", str(flight), "--out", str(tmp_path / "p.toml"), "--json"])
    r = json.loads(capsys.readouterr().out)
    assert rc == 1 and r["profile"] is None and "thrust_scale_n" in r["errors"]["profile"]
    assert not (tmp_path / "p.toml").exists()


@pytest.mark.parametrize("argv", [["identify"], ["identify", "x.tlog", "--target", "udp:1.2.3.4:5"]])
def test_cli_wants_exactly_one_source(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    assert "either FLIGHT" in capsys.readouterr().err


def test_cli_on_a_flight_without_excitation_is_one_line_and_rc_1(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    flight = tmp_path / "quiet.tlog"
    write_synthetic_tlog(flight, excite=False, duration_s=15.0)
    assert main(["identify", str(flight)]) == 1
    out = capsys.readouterr().out.strip()
    assert len(out.splitlines()) == 1 and "no excitation" in out
