"""The PX4 SIH-like mock config: new keys validated, ``extends``, SIH's mass and thrust scale."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl_mock.config import ConfigError, default_config, load_config

from .test_config import MOCK_TOML

PX4SIH_TOML = MOCK_TOML.parent / "mock_px4sih.toml"


def test_defaults_keep_todays_mock() -> None:
    """No delay, no thrust lag, no drag, no motor limit, exact telemetry: the demo's mock."""
    cfg = default_config()
    v, e = cfg.vehicle, cfg.estimate
    assert (v.rate_delay_s, v.thrust_tau_s, v.drag_n_per_m_s) == (0.0, 0.0, 0.0)
    assert (v.roll_pitch_accel_rad_s2, v.yaw_accel_rad_s2) == (0.0, 0.0)
    assert v.rate_tau_s == 0.02
    noisy = [name for name in type(e).__dataclass_fields__
             if not name.endswith("tau_s") and name not in ("seed", "ground_drift_scale")
             and getattr(e, name)]
    assert noisy == []


def test_px4sih_has_sih_mass_thrust_scale_and_measured_response() -> None:
    cfg = load_config(PX4SIH_TOML)
    assert cfg.plant.mass_kg == 1.0 and not cfg.plant.disturbance  # SIH_MASS, no wind
    assert cfg.vehicle.thrust_max_n == 20.0  # 4 x SIH_T_MAX 5 N
    assert cfg.vehicle.thrust_tau_s == 0.05  # SIH_T_TAU
    assert cfg.vehicle.drag_n_per_m_s == 1.0  # SIH_KDV
    assert cfg.vehicle.rate_loop == "px4"  # PX4's rate PID with PX4's gains, SIH's inertia
    assert (cfg.vehicle.rate_p_roll_pitch, cfg.vehicle.rate_i_roll_pitch,
            cfg.vehicle.rate_d_roll_pitch) == (0.15, 0.2, 0.003)
    assert cfg.vehicle.roll_pitch_accel_rad_s2 == pytest.approx(4 * 0.2 * 5.0 / 0.025)
    assert cfg.cascade.mpc_thr_hover == pytest.approx(9.81 / 20.0, abs=0.01)
    assert cfg.estimate.position_drift_z_m > 0.0 and cfg.estimate.rate_noise_rad_s > 0.0
    # everything it does not state comes from mock.toml
    assert cfg.link == default_config().link and cfg.telemetry == default_config().telemetry


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(("old", "new", "needle"), [
    ("rate_delay_s = 0.0 ", "rate_delay_s = -0.01 ", "vehicle.rate_delay_s"),
    ("rate_delay_s = 0.0 ", "rate_delay_s = 2.0 ", "vehicle.rate_delay_s"),
    ("thrust_tau_s = 0.0 ", "thrust_tau_s = \"slow\" ", "vehicle.thrust_tau_s"),
    ("drag_n_per_m_s = 0.0 ", "drag_n_per_m_s = -1.0 ", "vehicle.drag_n_per_m_s"),
    ("velocity_drift_tau_s = 2.5 ", "velocity_drift_tau_s = 0.0 ", "estimate.velocity_drift_tau_s"),
    ("flight_rate_noise_tau_s = 0.03 ", "flight_rate_noise_tau_s = 0.0 ",
     "estimate.flight_rate_noise_tau_s"),
    ("attitude_delay_s = 0.0 ", "attitude_delay_s = 1.5 ", "estimate.attitude_delay_s"),
    ("position_noise_m = 0.0 ", "position_noise_m = -0.1 ", "estimate.position_noise_m"),
    ("seed = 3 ", "seed = 3.5 ", "estimate.seed"),
    ("rate_noise_rad_s = 0.0 ", "rate_noise_rad_s = 0.0\nrate_bias = 1.0 ", "estimate.rate_bias"),
    ("[estimate]", "[estimates]", "estimates"),
])
def test_bad_new_key_is_an_error_naming_key_and_file(tmp_path: Path, old: str, new: str,
                                                     needle: str) -> None:
    text = MOCK_TOML.read_text()
    assert old in text
    path = _write(tmp_path, "m.toml", text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert needle in str(info.value) and str(path) in str(info.value)


def test_extends_states_only_what_differs(tmp_path: Path) -> None:
    path = _write(tmp_path, "x.toml", f'extends = "{MOCK_TOML}"\n[vehicle]\nrate_delay_s = 0.04\n'
                  "[estimate]\nposition_noise_m = 0.01\n[telemetry.onboard]\nattitude = 250.0\n")
    cfg = load_config(path)
    base = default_config()
    assert cfg.vehicle.rate_delay_s == 0.04 and cfg.estimate.position_noise_m == 0.01
    assert cfg.telemetry.onboard.attitude == 250.0  # nested tables merge key by key
    assert cfg.telemetry.onboard.local_position_ned == base.telemetry.onboard.local_position_ned
    assert cfg.vehicle.thrust_max_n == base.vehicle.thrust_max_n and cfg.plant == base.plant


def test_extends_chain_and_relative_path(tmp_path: Path) -> None:
    _write(tmp_path, "base.toml", MOCK_TOML.read_text())
    _write(tmp_path, "mid.toml", 'extends = "base.toml"\n[plant]\nmass_kg = 1.0\n')
    top = _write(tmp_path, "top.toml", 'extends = "mid.toml"\n[vehicle]\nthrust_max_n = 20.0\n')
    cfg = load_config(top)
    assert cfg.plant.mass_kg == 1.0 and cfg.vehicle.thrust_max_n == 20.0


def test_extends_cycle_is_an_error(tmp_path: Path) -> None:
    _write(tmp_path, "a.toml", 'extends = "b.toml"\n')
    _write(tmp_path, "b.toml", 'extends = "a.toml"\n')
    with pytest.raises(ConfigError, match="cycle"):
        load_config(tmp_path / "a.toml")


def test_unknown_key_in_an_extending_file_is_an_error(tmp_path: Path) -> None:
    path = _write(tmp_path, "x.toml", f'extends = "{MOCK_TOML}"\n[vehicle]\nrate_delay = 0.04\n')
    with pytest.raises(ConfigError, match="vehicle.rate_delay'"):
        load_config(path)


def test_extends_a_missing_file_is_an_error(tmp_path: Path) -> None:
    path = _write(tmp_path, "x.toml", 'extends = "nowhere.toml"\n')
    with pytest.raises(ConfigError, match="no such file"):
        load_config(path)


def test_px4_rate_loop_needs_the_inertia(tmp_path: Path) -> None:
    path = _write(tmp_path, "x.toml", f'extends = "{PX4SIH_TOML}"\n[vehicle]\n'
                  "roll_pitch_accel_rad_s2 = 0.0\n")
    with pytest.raises(ConfigError, match="rate_loop"):
        load_config(path)


def test_unknown_rate_loop_is_an_error(tmp_path: Path) -> None:
    path = _write(tmp_path, "x.toml", f'extends = "{MOCK_TOML}"\n[vehicle]\nrate_loop = "pid"\n')
    with pytest.raises(ConfigError, match="vehicle.rate_loop"):
        load_config(path)
