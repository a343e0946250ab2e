"""Reading a recorded flight and identifying the vehicle from it: synthetic tlogs, known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from companion.identify.analyze import AnalysisOptions, analyze
from companion.identify.fit import IdentificationError
from companion.identify.flightdata import read_flight
from tests.identify.synth import write_synthetic_tlog


@pytest.fixture(scope="module")
def px4_like(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("id") / "flight.tlog"
    write_synthetic_tlog(path, delay_s=0.048, tau_s=0.08, speed=4.0, hover=0.49)
    return path


def test_reads_state_commands_and_modes_apart(px4_like: Path) -> None:
    d = read_flight(px4_like)
    assert d.autopilot == (1, 1) and d.rate_source == "ATTITUDE_QUATERNION"
    assert d.att_boot_s.size == d.pos_boot_s.size == d.cmd_wall_s.size == 3000
    assert d.hb_wall_s.size == 30  # the companion's own heartbeats (autopilot invalid) are not
    assert d.hb_armed.sum() == 27 and set(d.hb_main_mode.tolist()) == {4, 6}
    assert np.all(np.diff(d.att_wall_s) >= 0) and d.frames_undecodable == 0
    assert d.r33 == pytest.approx(np.cos(d.tilt_rad))


def test_identifies_delay_lag_and_hover_thrust_through_a_4x_clock(px4_like: Path) -> None:
    r = analyze(read_flight(px4_like), AnalysisOptions(nominal_mass_kg=0.85))
    assert r["errors"] == {}
    for axis in ("roll", "pitch", "yaw"):
        a = r["axes"][axis]
        # the command takes effect 1.5 ms after the sample it answers: part of the loop delay
        assert a["delay_s"] == pytest.approx(0.048 + 0.0015, abs=0.001), axis
        assert a["tau_s"] == pytest.approx(0.08, rel=0.06), axis
        assert a["r2"] > 0.99 and a["gain"] == pytest.approx(1.0, abs=0.03)
    assert r["rate_delay_s"] == pytest.approx(0.0495, abs=0.001)
    assert r["rate_tau_s"] == pytest.approx(0.08, rel=0.03)
    assert r["hover_thrust_norm"] == pytest.approx(0.49, rel=0.01)
    assert r["accel_per_norm_m_s2"] == pytest.approx(9.81 / 0.49, rel=0.01)
    assert r["thrust_scale_n"] == pytest.approx(0.85 * 9.81 / 0.49, rel=0.01)
    assert r["thrust_tau_s"] == pytest.approx(0.05, rel=0.2)
    # on the ground before arming nothing was fitted
    assert r["windows"][0][0] >= 3.0


def test_the_same_flight_on_a_real_time_clock_gives_the_same_answer(tmp_path: Path) -> None:
    path = tmp_path / "f.tlog"
    write_synthetic_tlog(path, delay_s=0.048, tau_s=0.08, speed=1.0)
    r = analyze(read_flight(path))
    assert r["rate_delay_s"] == pytest.approx(0.0495, abs=0.001)
    assert r["rate_tau_s"] == pytest.approx(0.08, rel=0.06)
    assert r["thrust_scale_n"] is None  # no nominal mass given


def test_a_flight_without_excitation_says_so(tmp_path: Path) -> None:
    path = tmp_path / "quiet.tlog"
    write_synthetic_tlog(path, excite=False)
    with pytest.raises(IdentificationError, match="no excitation"):
        analyze(read_flight(path))


def test_a_flight_at_full_thrust_is_not_fitted(tmp_path: Path) -> None:
    """Commanded thrust at PX4's bound (a vehicle fighting a saturation): no linear model holds,
    so nothing of it is fitted rather than a hover thrust made up from it."""
    path = tmp_path / "saturated.tlog"
    write_synthetic_tlog(path, hover=0.995, duration_s=20.0)
    with pytest.raises(IdentificationError, match="usable samples"):
        analyze(read_flight(path))


def test_a_tlog_without_telemetry_is_a_one_line_error(tmp_path: Path) -> None:
    path = tmp_path / "empty.tlog"
    path.write_bytes(b"")
    with pytest.raises(ValueError, match="no ATTITUDE"):
        read_flight(path)
    with pytest.raises(ValueError, match="no such tlog"):
        read_flight(tmp_path / "missing.tlog")
