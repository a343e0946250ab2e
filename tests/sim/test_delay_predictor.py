"""The state predictor in the closed loop: a 50 ms loop delay, in process (issue 12 item 3)."""

from __future__ import annotations

import pytest

from companion.config import load_config, replace_section
from companion.sim.metrics import summarize
from companion.sim.reference import ReportSettings
from companion.sim.runner import run

DELAY_S = 0.05


def _flight(kind: str) -> dict:
    cfg = load_config("configs/mock_case2.toml")
    cfg = replace_section(cfg, "simulation", dt_s=0.01)  # companion run's 100 Hz state
    cfg = replace_section(cfg, "vehicle", rate_delay_s=DELAY_S)
    cfg = replace_section(cfg, "predictor", kind=kind)
    res = run(cfg, ReportSettings(20.0, 0.005), seed=0, uplink_delay_s=DELAY_S, duration_s=15.0)
    return summarize(res, 5.0)


@pytest.mark.slow
def test_predictor_keeps_tracking_across_a_50_ms_delay() -> None:
    without = _flight("none")
    with_pred = _flight("smith")
    # measured: 1.5 m without, 0.04 m with (20 s, seed 0)
    assert without["rmse_ep_m"] is None or without["rmse_ep_m"] > 0.3
    assert with_pred["rmse_ep_m"] is not None and with_pred["rmse_ep_m"] < 0.06
    assert with_pred["setpoints_per_s"] < 15.0


def _slow_state_flight(kind: str, state_hz: float) -> dict:
    cfg = load_config("configs/mock_case2.toml")
    cfg = replace_section(cfg, "vehicle", rate_delay_s=DELAY_S)
    cfg = replace_section(cfg, "predictor", kind=kind)
    res = run(cfg, ReportSettings(20.0, 0.005), seed=0, uplink_delay_s=DELAY_S, duration_s=10.0,
              state_rate_hz=state_hz)
    return summarize(res, 5.0)


@pytest.mark.slow
def test_predictor_bridges_25_hz_state_across_a_50_ms_delay() -> None:
    """Issue 13 item 3: state samples at 25 Hz, the controller at 1 kHz; the predictor bridges
    from the newest sample (disturbance observer once per sample, the sample's step phased in)."""
    held = _slow_state_flight("none", 25.0)
    bridged = _slow_state_flight("smith", 25.0)
    # measured (20 s, seed 0): 3.3 m holding the sample without a predictor, 0.031-0.034 m bridged
    assert held["rmse_ep_m"] is None or held["rmse_ep_m"] > 0.3
    assert bridged["rmse_ep_m"] is not None and bridged["rmse_ep_m"] < 0.05


def _jittered_flight(seed: int, jitter_s: float, **gains: object) -> dict:
    """The radio config's loop (14 Hz state bridged, the predictor modelling the mean delay)
    with every command waiting 30 ms + U(0, jitter) ms, in order, as over a SiK radio."""
    cfg = load_config("configs/mock_case2_radio.toml")
    cfg = replace_section(cfg, "simulation", dt_s=0.01)
    cfg = replace_section(cfg, "vehicle", rate_delay_s=0.03 + jitter_s / 2, rate_lead_scale=0.0)
    cfg = replace_section(cfg, "predictor", link_delay="none")
    if gains:
        cfg = replace_section(cfg, "gains", **gains)
    res = run(cfg, ReportSettings(20.0, 0.005), seed=seed, uplink_delay_s=0.03, duration_s=15.0,
              state_rate_hz=14.0, uplink_jitter_s=jitter_s)
    return summarize(res, 5.0)


@pytest.mark.slow
def test_a_150_ms_wide_uplink_jitter_is_flown_without_the_lead_and_a_slower_observer() -> None:
    """Issue 13: the uplink's variable wait.  Measured (15 s, seeds 0-2, 30 ms + U(0, 150) ms,
    the radio config's loop with 0.5 x K_1): with a 20 ms lead and K_eta 10, 0.59, 0.18, 0.47 m at 32-60
    setpoints/s; without the lead 0.16, 0.10, 0.14 m; without the lead and with K_eta 5 0.107,
    0.074, 0.072 m at 12-13 setpoints/s.  Same seed, same flight."""
    gains = {"k_eta_kg_s": (5.0, 5.0, 5.0), "k1_1_s": (4.0, 4.5, 4.5)}  # 0.5 x K_1, as measured
    runs = [_jittered_flight(s, 0.15, **gains) for s in (0, 1, 2)]
    assert all(r["rmse_ep_m"] is not None and r["rmse_ep_m"] < 0.15 for r in runs), runs
    again = _jittered_flight(1, 0.15, **gains)
    assert (again["rmse_ep_m"], again["setpoints_per_s"]) == (runs[1]["rmse_ep_m"],
                                                              runs[1]["setpoints_per_s"])


def _late_samples_flight(seed: int, delay_s: float, jitter_s: float) -> dict:
    cfg = load_config("configs/mock_case2_radio.toml")
    cfg = replace_section(cfg, "simulation", dt_s=0.01)
    cfg = replace_section(cfg, "vehicle", rate_delay_s=0.02)
    cfg = replace_section(cfg, "predictor", link_delay="none")
    res = run(cfg, ReportSettings(20.0, 0.005), seed=seed, uplink_delay_s=0.02, duration_s=12.0,
              state_rate_hz=14.0, downlink_delay_s=delay_s, downlink_jitter_s=jitter_s)
    return summarize(res, 5.0)


@pytest.mark.slow
def test_state_samples_that_arrive_late_are_bridged_from_their_own_time() -> None:
    """Issue 13: over a radio each state sample arrives 10-90 ms after it was taken; stamped,
    the bridge predicts from it over its age.  Measured (12 s, seed 0): 0.051 m on time, 0.061 m
    100 ms late, 0.063 m 10 ms + U(0, 80) ms late."""
    on_time = _late_samples_flight(0, 0.0, 0.0)
    late = _late_samples_flight(0, 0.1, 0.0)
    jittered = _late_samples_flight(0, 0.01, 0.08)
    for r in (on_time, late, jittered):
        assert r["rmse_ep_m"] is not None and r["rmse_ep_m"] < 0.08, (on_time, late, jittered)
    assert late["rmse_ep_m"] != on_time["rmse_ep_m"] != jittered["rmse_ep_m"]  # they did arrive late
