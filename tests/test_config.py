"""Bad configuration is refused with a message naming the key and the file."""

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from companion.config import ConfigError, load_config, replace_section

CASE2 = Path("configs/paper_case2.toml").read_text()


def _write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", ["paper_case1", "paper_case2"])
def test_shipped_configs_load(name):
    cfg = load_config(f"configs/{name}.toml")
    assert cfg.plant.mass_kg == 0.53 and cfg.vehicle.nominal_mass_kg < cfg.plant.mass_kg


@pytest.mark.parametrize(
    "old, new, words",
    [
        ("w_r = 2.0", "w_r = 2.0\nw_rr = 3.0", ["gains.w_rr", "unknown"]),
        ("k_r = 12.0", "k_r = -12.0", ["gains.k_r", "> 0"]),
        ("k2_kg_s = [1.8, 1.6, 0.91]", "k2_kg_s = [1.8, -1.6, 0.91]", ["gains.k2_kg_s", "> 0"]),
        ("lambda1 = 1.6", "lambda1 = -0.5", ["observer.lambda1", "Hurwitz"]),
        ("epsilon_s = 0.08", "", ["observer.epsilon_s", "missing"]),
        ("sigma = 0.2", "sigma = \"x\"", ["fuzzy.sigma", "number"]),
        ("zeta_p_s = [0.02, 0.02, 0.02]", "zeta_p_s = [0.02, 0.02]", ["gains.zeta_p_s", "3"]),
        ("law = \"printed\"", "law = \"other\"", ["fuzzy.law", "printed"]),
        ("max_silence_s = 0.5", "max_silence_s = 1.5", ["trigger.max_silence_s", "COM_OF_LOSS_T"]),
    ],
)
def test_bad_values_are_refused_naming_key_and_file(tmp_path, old, new, words):
    assert old in CASE2
    path = _write(tmp_path, CASE2.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    msg = str(err.value)
    assert str(path) in msg
    for w in words:
        assert w in msg


def test_unknown_section_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown section '\[extra\]'"):
        load_config(_write(tmp_path, CASE2 + "\n[extra]\na = 1\n"))
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(_write(tmp_path, "[vehicle\n"))
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.toml")


def test_cli_reports_a_bad_config_in_one_line_and_exits_2(tmp_path):
    path = _write(tmp_path, CASE2.replace("k_r = 12.0", "k_r = -1.0"))
    proc = subprocess.run([sys.executable, "-m", "companion", "simulate", "--config", str(path),
                           "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "gains.k_r" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_config_that_extends_another_changes_only_what_it_states(tmp_path):
    (tmp_path / "base.toml").write_text(CASE2)
    (tmp_path / "sub").mkdir()
    child = tmp_path / "sub" / "child.toml"
    child.write_text('extends = "../base.toml"\n[gains]\nk_r = 6.0\n')
    base, cfg = load_config(tmp_path / "base.toml"), load_config(child)
    assert cfg.gains.k_r == 6.0
    assert cfg.gains.k1_1_s == base.gains.k1_1_s and cfg.trigger == base.trigger
    # and a mistake in the child is still named with the child's path
    child.write_text('extends = "../base.toml"\n[gains]\nk_r = -6.0\n')
    with pytest.raises(ConfigError, match=r"child\.toml.*gains\.k_r"):
        load_config(child)


def test_extends_refuses_cycles_missing_bases_and_non_strings(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(ConfigError, match="cycle"):
        load_config(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text('extends = "nope.toml"\n')
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "c.toml")
    (tmp_path / "d.toml").write_text("extends = 3\n")
    with pytest.raises(ConfigError, match="extends"):
        load_config(tmp_path / "d.toml")


def test_the_link_profile_changes_only_k1_y_and_the_smoother():
    flight = load_config("configs/mock_case2.toml")
    link = load_config("configs/mock_case2_lowrate.toml")
    assert link.gains.k1_1_s == tuple(0.75 * k for k in flight.gains.k1_1_s)
    assert (link.trigger.y, link.conditioning.smoother_hz) == (0.3, 0.7)
    same = replace_section(link, "gains", k1_1_s=flight.gains.k1_1_s)
    same = replace_section(same, "trigger", y=flight.trigger.y)
    same = replace_section(same, "conditioning", smoother_hz=flight.conditioning.smoother_hz)
    assert replace(same, source=flight.source) == flight


@pytest.mark.parametrize("hz", [10.0, 5000.0])
def test_a_state_stream_rate_outside_the_dt_clamp_is_refused(tmp_path, hz):
    src = CASE2.replace("state_stream_hz = 100.0", f"state_stream_hz = {hz}")
    with pytest.raises(ConfigError, match="flight.state_stream_hz"):
        load_config(_write(tmp_path, src))


def test_link_section_is_optional_and_absent_means_no_limit():
    cfg = load_config("configs/paper_case2.toml")
    assert cfg.link.capacity_bytes_s == 0.0 and cfg.link.max_share == 1.0


@pytest.mark.parametrize(
    "table, words",
    [
        ("[link]\ncapacity_bytes_s = -1.0\n", ["link.capacity_bytes_s", ">= 0"]),
        ("[link]\nmax_share = 1.5\n", ["link.max_share", "(0, 1]"]),
        ("[link]\nmax_share = 0.0\n", ["link.max_share", "> 0"]),
        ("[link]\nresend_attempts = 11\n", ["link.resend_attempts", "0..10"]),
        ("[link]\ncapacity = 5760\n", ["link.capacity", "unknown"]),
    ],
)
def test_bad_link_values_are_refused(tmp_path, table, words):
    path = _write(tmp_path, CASE2 + "\n" + table)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    for w in words:
        assert w in str(err.value)


def test_link_section_is_read(tmp_path):
    cfg = load_config(_write(tmp_path, CASE2 + "\n[link]\ncapacity_bytes_s = 5760.0\n"
                             "max_share = 0.6\n"))
    assert (cfg.link.capacity_bytes_s, cfg.link.max_share) == (5760.0, 0.6)
