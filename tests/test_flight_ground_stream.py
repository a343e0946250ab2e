"""The setpoint stream on the ground (entry, then the spool-up ramp) keeps PX4 in OFFBOARD.

PX4 leaves OFFBOARD COM_OF_LOSS_T (1 s) after the last setpoint *arrived*.  Over
sik57600_lossy a spool-up that sent one setpoint per 0.5 N step (~4.5 per second, and only
when a state sample arrived) lost all of them to one burst in 2 flights of 24
(benchmarks/link_error_budget.py --profile sik57600_lossy): an offboard failsafe before
lift-off.  Now the ramp streams at the entry stream's rate, and with a bridged predictor
(ClockTick between state samples) both streams go out on the autopilot's clock even while the
downlink is silent.
"""

from __future__ import annotations

import itertools
from pathlib import Path

from companion.config import load_config, replace_section
from companion.flight import ClockTick, CommandAction, FlightCore, FlightOptions, SetpointAction
from companion.link import events as ev

ROOT = Path(__file__).resolve().parents[1]
Q_LEVEL = (1.0, 0.0, 0.0, 0.0)


class Ground:
    """A core on the ground: state every ``dt_ms`` until told to go silent; records setpoints."""

    def __init__(self, config: str) -> None:
        cfg = replace_section(load_config(ROOT / "configs" / config), "safety",
                              saturation_fraction=2.0)
        self.core = FlightCore(cfg, FlightOptions(duration_s=1.0, settle_s=0.2,
                                                  reference="builtin"))
        self.t_ms = 1000
        self.setpoints: list[SetpointAction] = []

    def feed(self, event: object) -> list[object]:
        out = self.core.feed(event)
        self.setpoints += [a for a in out if isinstance(a, SetpointAction)]
        return out

    def sample(self, dt_ms: int = 10) -> list[object]:
        self.t_ms += dt_ms
        out = self.feed(ev.AttitudeQuaternion(self.t_ms, Q_LEVEL, (0.0, 0.0, 0.0)))
        return out + self.feed(ev.LocalPosition(self.t_ms, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))

    def ticks(self, duration_ms: int, dt_ms: int = 10) -> None:
        """The downlink is silent: only the driver's clock goes on."""
        for _ in range(duration_ms // dt_ms):
            self.t_ms += dt_ms
            self.feed(ClockTick(self.t_ms / 1000.0))

    def connect(self) -> None:
        self.feed(ev.AutopilotConnected(1, 1))
        # TIMESYNC converged (a bridged config waits for the link's clock before arming)
        self.feed(ev.LinkTiming(0.1, 0.1, 0.1, 0.0, 1.0, 0.05, "filter", 0.05))

    def to_armed(self) -> None:
        self.connect()
        for _ in range(5000):
            if CommandAction("offboard") in self.sample():
                break
        self.feed(ev.ModeChanged("AUTO.LOITER", "OFFBOARD", 6, 0))
        self.feed(ev.ArmedChanged(True))
        self.sample()
        assert self.core.sub_phase == "spoolup"


def _gaps(sps: list[SetpointAction]) -> list[float]:
    return [b.t_s - a.t_s for a, b in itertools.pairwise(sps)]


def test_the_spool_up_streams_at_the_entry_rate_not_per_thrust_step() -> None:
    g = Ground("mock_case2.toml")  # no bridge: one step per state sample
    g.to_armed()
    n0 = len(g.setpoints)
    for _ in range(50):  # 0.5 s on the ground, state at 100 Hz
        g.sample()
    ramp = [a for a in g.setpoints[n0 - 1:] if a.cause == "spoolup"]
    period = FlightOptions().entry_period_s
    assert len(ramp) >= 0.5 / period
    assert max(_gaps(ramp)) <= period + 0.011
    assert [a.thrust_norm for a in ramp] == sorted(a.thrust_norm for a in ramp)  # the ramp


def test_with_a_bridge_the_spool_up_goes_on_while_the_downlink_is_silent() -> None:
    g = Ground("mock_case2_sik.toml")  # bridge_hz 100: ClockTick between samples
    g.to_armed()
    n0 = len(g.setpoints)
    g.ticks(600)  # no state for 0.6 s: a downlink burst
    during = g.setpoints[n0:]
    assert during and {a.cause for a in during} == {"spoolup"}
    assert max(_gaps(g.setpoints[n0 - 1:])) <= FlightOptions().entry_period_s + 0.011
    assert during[-1].thrust_norm > during[0].thrust_norm  # the ramp goes on with the time


def test_with_a_bridge_the_entry_stream_goes_on_while_the_downlink_is_silent() -> None:
    g = Ground("mock_case2_sik.toml")
    g.connect()
    for _ in range(3):
        g.sample()
    assert g.core.phase == "entry" and g.setpoints
    n0 = len(g.setpoints)
    g.ticks(400)
    during = g.setpoints[n0:]
    assert during and {a.cause for a in during} == {"entry"}
    assert max(_gaps(g.setpoints[n0 - 1:])) <= FlightOptions().entry_period_s + 0.011

