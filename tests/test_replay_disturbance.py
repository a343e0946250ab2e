"""Replay's disturbance figure compares like with like: D_hat against the D it estimates.

A recorded flight of a vehicle heavier than the controller believes (m = 0.53 kg, m_o = 0.45 kg,
as in Case 2) whose D_hat is exactly what (24) leaves to the observer: m_o d + (m_o/m - 1) f
minus the fuzzy term.  Drawn against m d alone (what replay did), D_hat looked 0.8 N off on z.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.flightlog.recorder import open_recorder
from companion.flightlog.replay import write_replay
from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d
from companion.plots import D_ESTIMATED_LABEL, D_EXTERNAL_LABEL, D_LUMPED_LABEL

M, M_O, G = 0.53, 0.45, 9.81
T0_S = 1_700_000_000.0


def _wind(t_s: float) -> list[float]:
    return [0.3 * math.sin(t_s), 0.1, 0.2 * math.cos(2 * t_s)]  # m/s^2


def _fuzzy(t_s: float) -> list[float]:
    return [0.0, 0.05, 0.1 + 0.05 * t_s]  # N


def _flight(tmp: Path, *, record_fuzzy: bool = True, record_start: bool = True) -> Path:
    tlog = tmp / "flight.tlog"
    ap = MavlinkCodec(1, 1)
    clock_s = [T0_S]
    with open_recorder(tlog, clock=lambda: clock_s[0]) as rec:
        if record_start:
            rec.record_event("flight_start", config={"vehicle": {"nominal_mass_kg": M_O}})
        for k in range(150):
            t_s = k * 0.02
            clock_s[0] = T0_S + t_s
            rec.record_frame(ap.encode(d.MAVLink_local_position_ned_message(
                round(t_s * 1000), 0, 0, -2, 0, 0, 0)), "rx")
            f = np.array([0.0, 0.0, -M * G])  # level hover: f = -T r3, T = m g
            lumped = M_O * np.array(_wind(t_s)) + (M_O / M - 1.0) * f
            sig = {"t_s": t_s, "e_p_m": [0.0, 0.0, 0.0],
                   "d_hat_n": list(lumped - np.array(_fuzzy(t_s)))}
            if record_fuzzy:
                sig["varpi_theta_n"] = _fuzzy(t_s)
            rec.record_step(sig, t_s)
    with (tmp / "mock-truth.jsonl").open("w") as fh:
        fh.write(json.dumps({"kind": "header", "schema": "sitl_mock.truth/1", "mass_kg": M}) + "\n")
        for k in range(301):
            t_s = k / 100
            fh.write(json.dumps({"kind": "state", "t_s": t_s, "time_boot_ms": k * 10,
                                 "q_wxyz": [1.0, 0.0, 0.0, 0.0], "thrust_n": M * G,
                                 "d_ned_m_s2": _wind(t_s), "mass_kg": M}) + "\n")
    return tlog


def test_d_hat_is_drawn_against_the_quantity_it_estimates(tmp_path: Path) -> None:
    tlog = _flight(tmp_path)
    res = write_replay(tlog, tmp_path / "out", truth=tmp_path / "mock-truth.jsonl")
    s = res.series
    assert s.d_true_label == D_ESTIMATED_LABEL
    # like with like: the estimate equals what it estimates (to the interpolation of the truth)
    assert np.abs(s.d_hat_n - s.d_true_n).max() < 1e-3
    # m d alone is drawn apart, and is what D_hat looked 0.8 N off from on z
    assert np.allclose(s.d_external_n, M * np.array([_wind(t) for t in s.t_s]), atol=1e-3)
    # D_hat - m d = dm g - dm d - fuzzy term on z (hover): the mass-mismatch term, 0.785 N
    z_gap = np.mean(s.d_hat_n[:, 2] - s.d_external_n[:, 2])
    assert z_gap == pytest.approx((M - M_O) * G - np.mean([_fuzzy(t)[2] for t in s.t_s])
                                  - (M - M_O) * np.mean([_wind(t)[2] for t in s.t_s]), abs=1e-3)
    assert z_gap > 0.5
    assert "fig_disturbance.png" in {p.name for p in res.figures}
    assert "m_o = 0.45 kg" in res.summary.read_text()


def test_without_the_fuzzy_term_the_lumped_term_is_drawn_and_named(tmp_path: Path) -> None:
    tlog = _flight(tmp_path, record_fuzzy=False)
    s = write_replay(tlog, tmp_path / "out", truth=tmp_path / "mock-truth.jsonl").series
    assert s.d_true_label == D_LUMPED_LABEL
    fuzzy = np.array([_fuzzy(t) for t in s.t_s])
    assert np.abs(s.d_hat_n + fuzzy - s.d_true_n).max() < 1e-3


def test_without_the_nominal_mass_only_md_is_drawn_and_said(tmp_path: Path) -> None:
    tlog = _flight(tmp_path, record_start=False)
    res = write_replay(tlog, tmp_path / "out", truth=tmp_path / "mock-truth.jsonl")
    assert res.series.d_true_label == D_EXTERNAL_LABEL and res.series.d_external_n is None
    assert "true D = m d only (no m_o in the sidecar)" in res.summary.read_text()
