"""From a loaded ``Config`` to the parameter values of the core and of the simulated plant."""

from __future__ import annotations

import math

from companion.config import Config
from companion.core.conditioning import ConditionerParams
from companion.core.controller import ControllerParams
from companion.core.predictor import PredictorParams
from companion.core.trigger import TriggerParams


def controller_params(cfg: Config) -> ControllerParams:
    """The controller's parameters (Tables I/II) as the pure core wants them."""
    tr = cfg.trigger
    return ControllerParams(
        m_o_kg=cfg.vehicle.nominal_mass_kg,
        g_m_s2=cfg.vehicle.gravity_m_s2,
        epsilon_s=cfg.observer.epsilon_s,
        lambda1=cfg.observer.lambda1,
        k1=cfg.gains.k1_1_s,
        k2=cfg.gains.k2_kg_s,
        zeta_p_s=cfg.gains.zeta_p_s,
        zeta_v_s=cfg.gains.zeta_v_s,
        w_r=cfg.gains.w_r,
        k_r=cfg.gains.k_r,
        k_eta=cfg.gains.k_eta_kg_s,
        k_yaw_1_s=cfg.gains.k_yaw_1_s,
        yaw_ref_rad=cfg.gains.yaw_ref_rad,
        centers=cfg.fuzzy.centers,
        inv_width_sq=1.0 / cfg.fuzzy.width_sq,
        gamma=cfg.fuzzy.gamma,
        sigma=cfg.fuzzy.sigma,
        law_sign=-1.0 if cfg.fuzzy.law == "printed" else 1.0,
        trigger=TriggerParams(
            theta1=tr.theta[0], theta2=tr.theta[1], theta3=tr.theta[2], y=tr.y,
            max_silence_s=tr.max_silence_s, thrust_deviation_n=tr.thrust_deviation_n,
            periodic=tr.transmit == "periodic", period_s=1.0 / tr.periodic_hz,
        ),
        thrust_hold=tr.thrust == "hold",
        thrust_max_n=cfg.limits.thrust_max_n,
        rate_max_rad_s=cfg.limits.rate_max_rad_s,
        tilt_max_rad=math.radians(cfg.limits.tilt_max_deg),
        min_lift_n=cfg.limits.min_lift_frac * cfg.vehicle.nominal_mass_kg * cfg.vehicle.gravity_m_s2,
        rate_lead_s=cfg.vehicle.rate_lead_scale * cfg.vehicle.rate_loop_tau_s,
        rate_lead_filter_hz=cfg.vehicle.rate_lead_filter_hz,
        omega_filter_hz=cfg.vehicle.rate_command_filter_hz,
        alpha_dot_measured=cfg.gains.alpha_dot == "measured",
        pi1_0_m=cfg.observer.pi1_0_m,
        pi2_0_m=cfg.observer.pi2_0_m,
    )


def conditioner_params(cfg: Config) -> ConditionerParams | None:
    """The reference conditioner's parameters, or None when reports go to the controller raw."""
    c = cfg.conditioning
    if c.kind == "none":
        return None
    return ConditionerParams(
        order=c.model_order, noise_m=c.noise_m, process_psd=c.process_psd,
        smoother_hz=c.smoother_hz, max_accel_m_s2=c.max_accel_m_s2, max_error_m=c.max_error_m,
        timeout_s=c.timeout_s, hold_decay_s=c.hold_decay_s,
    )


def predictor_params(cfg: Config) -> PredictorParams | None:
    """The state predictor's parameters, or None when the controller sees the state as measured."""
    pc, veh = cfg.predictor, cfg.vehicle
    if pc.kind == "none":
        return None
    return PredictorParams(
        delay_s=veh.rate_delay_s, rate_tau_s=veh.rate_loop_tau_s, thrust_tau_s=veh.thrust_tau_s,
        m_o_kg=veh.nominal_mass_kg, g_m_s2=veh.gravity_m_s2,
        horizon_s=pc.horizon_scale * veh.rate_delay_s, substep_s=pc.substep_s,
    )
