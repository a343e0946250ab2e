"""Mission settings of a flight beyond its config file (companion/flight/core.py).

``companion run`` / ``demo`` build one from their options; times are autopilot seconds.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class FlightOptions:
    """Mission settings beyond the config file (times are autopilot seconds)."""

    reference: str = "follow-target"  # follow-target | local-position | builtin
    duration_s: float = 20.0  # tracking time before landing, s
    settle_s: float = 5.0  # metrics start this long after tracking began, s
    entry_period_s: float = 0.05  # entry setpoint period (PX4 needs > 2 Hz), s
    attempts: int = 3  # submissions of a rejected OFFBOARD / arm / land command
    retry_s: float = 1.0  # wait before re-submitting a rejected command, s
    approach_timeout_s: float = 60.0  # take-off + approach must meet the target within this, s
    confirm_s: float = 5.0  # a heartbeat must show an ACK-accepted OFFBOARD / arm within this, s
    arm_idle_s: float = 1.0  # after an accepted arm ACK, PX4 idles the motors this long (COM_SPOOLUP_TIME), s
    climb_tolerance_m: float = 0.15  # climb done within this of the take-off point, m
    handover_m: float = 0.003  # approach reference this close to the target's: track, m
    handover_m_s: float = 0.02  # ... and this close in velocity, m/s
    # the config is the mock's default (no --config): fly only an autopilot whose
    # AUTOPILOT_VERSION says it is the built-in mock (uid b"MOCK"), asked for on connect
    mock_only: bool = False
    version_timeout_s: float = 5.0  # no AUTOPILOT_VERSION within this: not the mock, s
    version_retry_s: float = 0.5  # asked again this often meanwhile (a lossy link loses some), s

    def __post_init__(self) -> None:
        if self.reference not in ("follow-target", "local-position", "builtin"):
            raise ValueError(f"--reference must be follow-target, local-position or builtin, "
                             f"got {self.reference!r}")
        if not self.duration_s > 0:
            raise ValueError(f"--duration must be > 0, got {self.duration_s}")
