"""The reference as MAVLink would deliver it: 20 Hz reports with 5 mm noise (issue 5)."""

import functools

import numpy as np
import pytest

from companion.config import load_config, replace_section
from companion.sim.metrics import summarize
from companion.sim.reference import ReportSettings
from companion.sim.runner import run

FLIGHT = "configs/mock_case2.toml"
REPORTS = ReportSettings(rate_hz=20.0, noise_m=0.005)


@functools.lru_cache(maxsize=None)
def _flight(seed, conditioning="kalman"):
    cfg = load_config(FLIGHT)
    if conditioning == "none":  # the paper's observer on the raw, held reports
        cfg = replace_section(cfg, "conditioning", kind="none", velocity_source="observer")
    return summarize(run(cfg, REPORTS, seed=seed), cfg.simulation.settle_s)


def test_the_plain_observer_on_raw_reports_fires_at_nearly_every_step():
    """The problem the conditioning solves, reproduced."""
    s = _flight(0, "none")
    assert s["setpoints_per_s"] > 200


@pytest.mark.parametrize("seed", range(5))
def test_conditioned_reports_keep_tracking_and_the_savings(seed):
    s = _flight(seed)
    assert not s["diverged"]
    assert s["rmse_ep_m"] <= 0.03
    assert s["setpoints_per_s"] <= 10
    assert s["setpoints_per_s"] < 0.05 * _flight(0, "none")["setpoints_per_s"]


def test_a_3s_dropout_holds_near_the_frozen_reference_and_tracking_resumes_within_2s():
    cfg = load_config(FLIGHT)
    res = run(cfg, ReportSettings(20.0, 0.005, gap_s=(8.0, 3.0)), seed=1)
    t = res.t_s
    gap = (t >= 8.0) & (t < 11.0)
    # the reference the controller used comes to rest...
    frozen = res.p_ref_ned_m[(t >= 10.0) & (t < 11.0)]
    assert np.all(np.ptp(frozen, axis=0) < 0.01)
    # ...and the vehicle stays within 0.3 m of it
    assert np.max(np.linalg.norm(res.p_ned_m[gap] - res.p_ref_ned_m[gap], axis=1)) < 0.3
    # no failsafe: the keep-alive keeps the link under PX4's 1 s timeout throughout
    assert np.max(np.diff(res.tx_t_s)) <= cfg.trigger.max_silence_s + 1e-9
    # tracking of the true target resumes within 2 s of the reports' return
    back = t >= 13.0
    assert np.max(np.linalg.norm(res.e_p_m[back], axis=1)) < 0.1
