"""The controller's parameters, input, memory and output (companion/core/controller.py).

Values only: the step that reads and returns them is in controller.py, which re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from companion.core.observer import ObserverState
from companion.core.trigger import TriggerParams

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]


@dataclass(frozen=True, slots=True)
class ControllerParams:
    """Everything the step needs, in the units of the paper (SI)."""

    m_o_kg: float  # nominal mass m_o
    g_m_s2: float  # g
    epsilon_s: float  # observer (20)
    lambda1: float
    k1: Vec3  # K_1 diagonal, 1/s
    k2: Vec3  # K_2 diagonal, kg/s
    zeta_p_s: Vec3  # filter (17)
    zeta_v_s: Vec3  # filter (31)
    w_r: float
    k_r: float
    k_eta: Vec3  # K_eta diagonal, kg/s
    k_yaw_1_s: float
    yaw_ref_rad: float
    centers: tuple[float, ...]  # fuzzy centres c_k
    inv_width_sq: float  # 1 / xi^2
    gamma: float  # Gamma = gamma I
    sigma: float
    law_sign: float  # -1: (34) as printed; +1: the Lyapunov-consistent sign
    trigger: TriggerParams
    thrust_hold: bool  # True: T held between transmissions (one MAVLink message)
    thrust_max_n: float  # 0 = no saturation
    rate_max_rad_s: float  # 0 = no saturation
    # Lead on the transmitted rates for the autopilot's own rate loop (a first-order lag of time
    # constant tau reaches Omega + tau Omega_dot as Omega, to first order): transmit
    # Omega_hat + rate_lead_s * d/dt Omega_hat, the derivative low-passed at rate_lead_filter_hz.
    # 0 = off (the paper: rates applied instantly).
    rate_lead_s: float = 0.0
    # Bounds on the desired force f_bar_d (33), so r3d of (6) stays within tilt_max_rad of
    # vertical and at least min_lift_n of it points up (0 = off, the paper).  Why: where T_d
    # nears 0 (a vehicle shooting up, a large e_v) r3d of (6) swings freely and (37) spins the
    # vehicle at its rate limit; the cone is convex, so filter (31) keeps f_d inside it too.
    tilt_max_rad: float = 0.0
    min_lift_n: float = 0.0
    rate_lead_filter_hz: float = 8.0
    # First-order low-pass on Omega_hat (37) ahead of the trigger (36) and of what is sent, Hz
    # (0 = off, the paper).  Why: on an estimated state (PX4's EKF2) the differentiations of
    # filters (17), (31) and of D_hat (28) put 0.5-0.7 rad/s of noise above 4 Hz into the roll of
    # Omega_hat (measured, docs/px4-sitl.md); the autopilot's rate loop does not follow it,
    # but (36) fires on it, and each sample sent is integrated into attitude until the next.
    omega_filter_hz: float = 0.0
    # alpha_dot from the DSC filter (17) (the paper), or from the measured velocity:
    # alpha_dot = -K_1 (v - p_d_dot) + p_d_ddot, d/dt of alpha_bar (19) with the measured v in
    # place of the differentiated position.  Why: filter (17) differentiates e_p, and filter (31)
    # differentiates again; on PX4's EKF2 estimate (position residuals of 1-3 mm per 8 ms
    # sample, i.e. 0.1-0.25 m/s of apparent velocity) that chain alone asked for +-1-2 rad/s of
    # body-rate noise (measured).  The velocity estimate is 10x smoother (1-1.5 cm/s per sample).
    alpha_dot_measured: bool = False
    pi1_0_m: Vec3 = (0.0, 0.0, 0.0)
    pi2_0_m: Vec3 = (0.0, 0.0, 0.0)


class Measurement(NamedTuple):
    """What the controller receives at one step."""

    p_ned_m: Vec3
    v_ned_m_s: Vec3
    r_body_to_ned: Mat3  # row-major R
    p_ref_ned_m: Vec3  # reference p_d (the target's reported or conditioned position + offset)
    # p_d_dot from the reference conditioner; None: estimated by the high-gain observer (20)
    v_ref_ned_m_s: Vec3 | None = None
    # With a state predictor (companion/core/predictor.py) p, v, R above are predicted to the
    # instant the command takes effect; the disturbance observer (27)-(28) must then be fed the
    # *measured* velocity and the force acting at the measurement instant instead (running it on
    # its own prediction is an algebraic loop).  None: the same state as above, the force applied.
    v_do_ned_m_s: Vec3 | None = None
    force_do_n: Vec3 | None = None
    # p_d_ddot (the conditioner's), for alpha_dot from the measured velocity
    a_ref_ned_m_s2: Vec3 = (0.0, 0.0, 0.0)
    # The time v_do was measured, when state samples are slower than the control steps (the
    # predictor bridges between them): (27) then steps once per new sample, over the time since
    # the previous one, with force_do_n the thrust force averaged over that interval (a DO
    # faster than the samples would otherwise chase the model's own bridge). None: every step.
    t_do_s: float | None = None


class ControllerState(NamedTuple):
    """The controller's memory between steps (a value: each step returns a new one)."""

    t_s: float
    obs: ObserverState
    alpha_m_s: Vec3  # alpha, output of filter (17)
    f_d_n: Vec3  # f_d, output of filter (31)
    eta_hat: Vec3  # eta_hat of (27)
    theta: tuple[float, ...]  # Theta_hat, l x 3 flat
    varpi_held: tuple[float, ...]  # inputs of (34) held over the next step
    e_v_held: Vec3
    eta_goal: Vec3  # (27) relaxes eta_hat towards this with rate K_eta / m_o over the next step
    omega_held_rad_s: Vec3  # last transmitted Omega
    thrust_held_n: float  # last transmitted T
    t_last_tx_s: float | None
    omega_hat_prev_rad_s: Vec3 = (0.0, 0.0, 0.0)  # for the lead's derivative
    omega_hat_rate_rad_s2: Vec3 = (0.0, 0.0, 0.0)  # low-passed d/dt Omega_hat
    # with Measurement.v_do_ned_m_s (a predictor in front): the previous measured velocity; then
    # eta_hat holds D_hat itself and eta_goal the previous -(f + m_o g e3 + Theta^T varpi)
    v_do_prev_m_s: Vec3 | None = None
    t_do_prev_s: float | None = None  # Measurement.t_do_s of the sample behind v_do_prev_m_s
    omega_hat_lpf_rad_s: Vec3 = (0.0, 0.0, 0.0)  # Omega_hat low-passed (omega_filter_hz)


class StepOutput(NamedTuple):
    """Command and the signals the figures and the flight recorder need."""

    transmit: bool
    cause: str  # "" when nothing is transmitted
    thrust_n: float  # thrust applied over the next step (held or continuous)
    omega_frd_rad_s: Vec3  # body rates applied over the next step (held)
    thrust_cmd_n: float  # T of this step
    omega_hat_rad_s: Vec3  # Omega_hat of (37)
    trigger_value: float  # left-hand side of (36b)
    p_ref_dot_hat_m_s: Vec3
    e_p_m: Vec3
    e_v_m_s: Vec3
    d_hat_n: Vec3
    varpi_theta_n: Vec3  # Theta_hat^T varpi(Z)
    r3d: Vec3
