"""Leaving the ground: a thrust spool-up before the paper's controller takes over (ours).

Why: the paper's controller starts in the air.  Started on the ground (measured on PX4 SIH and
on the PX4-like mock), it fails three ways: the ground's reaction holds the vehicle, so the
disturbance observer (27) and the adaptive law (34) learn it as a disturbance (D_hat 6 N of a
9.8 N weight before lift-off) and the vehicle leaves with twice its weight in thrust; the climbing
reference runs away while the vehicle sits (e_p 0.6 m, e_v 2.3 m/s at lift-off), so it leaves in
a saturated transient; and the body rates it asks for are not flown against the ground's
contact, while a state predictor's free-flight model rotates.

So, as PX4's own take-off does, the vehicle first spools up: level body rates (zero), thrust
ramped from ``start_frac`` of the hover thrust at ``ramp_frac_per_s`` of it per second, until it
has risen ``liftoff_m`` above the point where it was armed.  Then the controller starts there,
at rest, with the reference starting from the vehicle, and D_hat(0) set to the force that was
found to hold the vehicle (hover thrust minus m_o g), so it does not drop back first.

Pure: time and position in, thrust out.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SpoolUp:
    """The ramp, from ``t0_s`` at ground height ``z0_ned_m``."""

    hover_n: float  # best guess of the hover thrust (identified, or m_o g), N
    thrust_max_n: float  # never ask for more, N
    t0_s: float  # autopilot time the ramp started, s
    z0_ned_m: float  # NED down of the arming point, m
    start_frac: float = 0.6  # of hover_n at t0
    ramp_frac_per_s: float = 0.6  # of hover_n per second
    liftoff_m: float = 0.05  # risen this far: airborne, m

    def thrust_n(self, t_s: float) -> float:
        """Thrust of the ramp at ``t_s`` (N), capped at ``thrust_max_n``."""
        frac = self.start_frac + self.ramp_frac_per_s * max(t_s - self.t0_s, 0.0)
        return min(self.hover_n * frac, self.thrust_max_n)

    def airborne(self, z_ned_m: float) -> bool:
        """True once the vehicle has risen ``liftoff_m`` above the arming point."""
        return z_ned_m < self.z0_ned_m - self.liftoff_m


def hover_thrust_n(hover_thrust_norm: float, thrust_max_n: float, m_o_kg: float,
                   g_m_s2: float) -> float:
    """The hover thrust: identified (normalized x scale) when known, else m_o g."""
    if hover_thrust_norm > 0.0 and thrust_max_n > 0.0:
        return hover_thrust_norm * thrust_max_n
    return m_o_kg * g_m_s2
