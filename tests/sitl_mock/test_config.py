"""Configuration: the shipped file equals the built-in defaults; bad files are named errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl_mock.config import ConfigError, default_config, load_config, with_instance

MOCK_TOML = Path(__file__).resolve().parents[2] / "configs" / "mock.toml"


def test_shipped_mock_toml_equals_defaults() -> None:
    assert load_config(MOCK_TOML) == default_config()


def test_defaults_are_px4_sitl_like() -> None:
    cfg = default_config()
    assert (cfg.link.onboard_local_port, cfg.link.onboard_remote_port) == (14580, 14540)
    assert (cfg.link.gcs_local_port, cfg.link.gcs_remote_port) == (18570, 14550)
    assert cfg.plant.mass_kg == 0.53 and cfg.plant.disturbance
    assert cfg.vehicle.thrust_max_n == pytest.approx(2 * 0.53 * 9.81, rel=0.01)
    assert cfg.autopilot.com_of_loss_t_s == 1.0


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "m.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("mass_kg = 0.53", "mass_kg = 0.53\nmass_lb = 1.2", "plant.mass_lb"),
        ("seed = 1 ", "", "plant.seed"),
        ("thrust_max_n = 10.4", "thrust_max_n = -10.4", "vehicle.thrust_max_n"),
        ("rate_hz = 20.0", 'rate_hz = "fast"', "target.rate_hz"),
        ("com_obl_rc_act = 5", "com_obl_rc_act = 2", "com_obl_rc_act"),
        ("[truth]", "[truths]", "truths"),
    ],
)
def test_bad_key_or_value_is_an_error_naming_key_and_file(
    tmp_path: Path, old: str, new: str, needle: str,
) -> None:
    text = MOCK_TOML.read_text()
    assert old in text
    path = _write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert needle in str(info.value) and str(path) in str(info.value)


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "absent.toml")


def test_instance_shifts_ports_as_px4() -> None:
    cfg = with_instance(default_config(), 2)
    assert cfg.link.onboard_local_port == 14582 and cfg.link.onboard_remote_port == 14542
    assert cfg.link.gcs_local_port == 18572 and cfg.link.gcs_remote_port == 14550
