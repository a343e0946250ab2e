"""[predictor] link_delay = "uplink" (issue 13): arm only on a converged TIMESYNC clock, model
the uplink's one-way delay on top of the vehicle's, and time ticks that do not step."""

from __future__ import annotations

from pathlib import Path

from companion.config import load_config, replace_section
from companion.flight import ClockTick, CommandAction, NoteAction, SetpointAction, StepAction
from companion.flight.inputs import decode_input, encode_input
from companion.link import events as ev
from tests.test_flight import Script

ROOT = Path(__file__).resolve().parents[1]
RADIO = load_config(ROOT / "configs" / "mock_case2_radio.toml")


def _timing(rtt_s: float, uplink_s: float | None) -> ev.LinkTiming:
    return ev.LinkTiming(rtt_s, rtt_s, rtt_s, 5.0, 1.0, 0.03, "filter", uplink_s)


def test_arming_waits_for_the_link_clock_and_then_models_the_uplink_alone() -> None:
    s = Script(cfg=RADIO)
    s.feed(ev.AutopilotConnected(1, 1))
    for _ in range(300):  # 3 s of state and target reports, TIMESYNC not converged yet
        s.sample()
    notes = [a.text for a in s.actions if isinstance(a, NoteAction)]
    assert any("link's clock (TIMESYNC)" in t for t in notes)
    assert not any(isinstance(a, SetpointAction) for a in s.actions)  # no entry stream yet
    s.feed(_timing(0.12, None))  # answered, not converged: the round trip for now, still waiting
    assert s.core.pp is not None
    assert abs(s.core.pp.delay_s - (RADIO.vehicle.rate_delay_s + 0.12)) < 1e-12
    s.sample()
    assert not any(isinstance(a, SetpointAction) for a in s.actions)
    s.feed(_timing(0.12, 0.05))  # converged: the uplink's 50 ms on the vehicle's own delay
    assert abs(s.core.pp.delay_s - (RADIO.vehicle.rate_delay_s + 0.05)) < 1e-12
    assert abs(s.core.pp.horizon_s - s.core.pp.delay_s) < 1e-12
    out = s.until(lambda a: a == CommandAction("offboard"))
    assert [a for a in out if isinstance(a, SetpointAction)]  # the entry stream began


def test_without_a_converging_clock_it_flies_over_the_round_trip_after_the_timeout() -> None:
    cfg = replace_section(RADIO, "flight", link_sync_timeout_s=1.0)
    s = Script(cfg=cfg)
    s.feed(ev.AutopilotConnected(1, 1))
    s.feed(_timing(0.2, None))
    s.until(lambda a: a == CommandAction("offboard"))
    warnings = [a.text for a in s.actions if isinstance(a, NoteAction) and a.kind == "warning"]
    assert any("TIMESYNC did not converge within 1 s" in w for w in warnings)
    assert s.core.pp is not None
    assert abs(s.core.pp.delay_s - (RADIO.vehicle.rate_delay_s + 0.2)) < 1e-12


def test_other_link_delay_modes_do_not_wait_for_the_clock() -> None:
    cfg = replace_section(RADIO, "predictor", link_delay="rtt")
    s = Script(cfg=cfg)
    s.feed(ev.AutopilotConnected(1, 1))
    s.until(lambda a: a == CommandAction("offboard"), max_samples=400)
    assert not any(isinstance(a, NoteAction) and "TIMESYNC" in a.text for a in s.actions)


def test_a_time_only_tick_moves_the_clock_without_a_control_step() -> None:
    s = Script(cfg=replace_section(RADIO, "flight", link_sync_timeout_s=0.5))
    s.to_flying()
    for _ in range(50):
        s.sample()
    t = s.t_ms / 1000.0 + 0.03
    steps_before = sum(isinstance(a, StepAction) for a in s.actions)
    assert s.feed(ClockTick(t, step=False)) == []
    assert sum(isinstance(a, StepAction) for a in s.actions) == steps_before
    assert any(isinstance(a, StepAction) for a in s.feed(ClockTick(t + 0.02)))  # a step tick


def test_a_recorded_input_without_a_newer_field_decodes_with_its_default() -> None:
    tick = decode_input({"type": "ClockTick", "data": {"t_s": 1.5}})  # a log from before `step`
    assert tick == ClockTick(1.5, True)
    timing = encode_input(_timing(0.1, 0.04))
    del timing["data"]["uplink_median_s"]
    assert decode_input(timing).uplink_median_s is None
    assert decode_input(encode_input(ClockTick(2.0, step=False))) == ClockTick(2.0, False)



def test_the_uplink_mode_needs_the_bridge(tmp_path: Path) -> None:
    import pytest

    from companion.config import ConfigError

    f = tmp_path / "no_bridge.toml"
    f.write_text(f'extends = "{ROOT / "configs" / "mock_case2_radio.toml"}"\n'
                 "[predictor]\nbridge_hz = 0.0\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="needs 'predictor.bridge_hz' > 0"):
        load_config(f)
