"""The paper's controller, Section IV: one pure step, state in, command out, dt passed in.

Per step, in this order (equation numbers of the paper):

1. integrate the disturbance observer (27) and the adaptive law (34) over the elapsed step with
   the inputs held from the previous step (both exactly: they are linear in their own state);
2. high-gain observer (20) with the new reference sample: p_d_dot_hat = pi2 / epsilon;
3. e_p (14), virtual control alpha_bar (19), DSC filter (17) -> alpha, alpha_dot;
4. e_v (15), fuzzy basis varpi(Z) (12), D_hat (28), intermediate force f_bar_d (33);
5. DSC filter (31) -> f_d, f_d_dot; T_d = |f_d|, r3d = -f_d / T_d (6),
   r3d_dot = -(I - r3d r3d^T) f_d_dot / T_d (docs/interpretations.md 3);
6. thrust T = T_d r3^T r3d, from (5) (docs/interpretations.md 2);
7. body rates Omega_hat (37), with a proportional yaw law as its free third component;
8. trigger rule (36) and the keep-alive: transmit or hold (zero-order hold of Omega and,
   by default, of T: both travel in one MAVLink message).

The filters (17), (31) are integrated exactly for a held input (first-order lag), so the step
is stable for any dt.  Everything is scalar Python on tuples: numpy's per-call overhead on
3-vectors costs more than the arithmetic (see benchmarks/bench_core.py).  The parameters,
input, memory and output are values of companion/core/controller_types.py (re-exported here).
"""

from __future__ import annotations

import math

from companion.core.controller_types import (
    ControllerParams,
    ControllerState,
    Mat3,
    Measurement,
    StepOutput,
    Vec3,
)
from companion.core.fuzzy import (
    VECTOR_RULES,
    adapt,
    adapt_np,
    fuzzy_basis,
    fuzzy_basis_np,
    theta_dot_varpi,
    theta_dot_varpi_np,
)
from companion.core.observer import ObserverState, discrete_matrices
from companion.core.trigger import decide

__all__ = ["ControllerParams", "ControllerState", "Mat3", "Measurement", "StepOutput", "Vec3",
           "init_state", "step"]


def _clamp(x: float, lim: float) -> float:
    return x if lim <= 0.0 else (lim if x > lim else (-lim if x < -lim else x))


def init_state(p: ControllerParams, m: Measurement, t_s: float,
               d_hat0_n: Vec3 = (0.0, 0.0, 0.0)) -> ControllerState:
    """Initial memory (docs/interpretations.md 7): alpha(0) = alpha_bar(0), f_d(0) = f_bar_d(0),
    eta_hat(0) = D_hat(0) - K_eta e_v(0) so that D_hat(0) = ``d_hat0_n`` (default 0: the
    paper's start; a take-off hands over the force found holding the vehicle), Theta_hat(0) = 0."""
    obs = ObserverState(p.pi1_0_m, p.pi2_0_m)
    inv_eps = 1.0 / p.epsilon_s
    pos, vel, ref = m.p_ned_m, m.v_ned_m_s, m.p_ref_ned_m
    e_p = tuple(pos[i] - ref[i] for i in range(3))
    vd = m.v_ref_ned_m_s if m.v_ref_ned_m_s is not None else tuple(x * inv_eps for x in p.pi2_0_m)
    alpha = tuple(-p.k1[i] * e_p[i] + vd[i] for i in range(3))
    e_v = tuple(vel[i] - alpha[i] for i in range(3))
    # with a predictor the observer runs on the measured velocity (Measurement.v_do_ned_m_s): its
    # first step adds K_eta (v_do - alpha), so it starts from that (else D_hat(0) would carry
    # K_eta times the prediction's velocity change: 8.7 N at a 200 ms lift-off, measured)
    v_obs = m.v_do_ned_m_s if m.v_do_ned_m_s is not None else vel
    eta = tuple(d_hat0_n[i] - p.k_eta[i] * (v_obs[i] - alpha[i]) for i in range(3))
    ge3 = (0.0, 0.0, p.g_m_s2)
    # f_bar_d (33) with alpha_dot = 0, Theta_hat = 0 and D_hat = d_hat0_n
    f_d = tuple(-p.k2[i] * e_v[i] - e_p[i] - p.m_o_kg * ge3[i] - d_hat0_n[i] for i in range(3))
    n = len(p.centers)
    zero3 = (0.0, 0.0, 0.0)
    return ControllerState(
        t_s, obs, alpha, f_d, eta, (0.0,) * (3 * n), (0.0,) * n, zero3, eta,  # type: ignore[arg-type]
        zero3, 0.0, None,
    )


def step(
    p: ControllerParams, s: ControllerState, m: Measurement, dt_s: float
) -> tuple[ControllerState, StepOutput]:
    """One control step at time ``s.t_s + dt_s``; see the module docstring for the order."""
    if not dt_s > 0.0:
        dt_s = 0.0
    t_s = s.t_s + dt_s
    m_o = p.m_o_kg
    g = p.g_m_s2

    # 1. disturbance observer (27) and adaptive law (34) over the elapsed step
    eta = s.eta_hat
    theta = s.theta
    v_do = m.v_do_ned_m_s
    if dt_s > 0.0 and v_do is None:
        goal = s.eta_goal
        k_eta = p.k_eta
        eta = (
            goal[0] + (eta[0] - goal[0]) * math.exp(-k_eta[0] / m_o * dt_s),
            goal[1] + (eta[1] - goal[1]) * math.exp(-k_eta[1] / m_o * dt_s),
            goal[2] + (eta[2] - goal[2]) * math.exp(-k_eta[2] / m_o * dt_s),
        )
    if dt_s > 0.0:
        if len(p.centers) > VECTOR_RULES:
            theta = adapt_np(theta, s.varpi_held, s.e_v_held, p.gamma, p.sigma, p.law_sign, dt_s)
        else:
            theta = adapt(theta, s.varpi_held, s.e_v_held, p.gamma, p.sigma, p.law_sign, dt_s)

    # 2. high-gain observer (20), unless the conditioner supplies the velocity
    ref = m.p_ref_ned_m
    p1, p2 = s.obs
    v_ref = m.v_ref_ned_m_s
    if v_ref is not None:
        vdx, vdy, vdz = v_ref
    elif dt_s > 0.0:
        a11, a12, a21, a22, b1, b2 = discrete_matrices(p.epsilon_s, p.lambda1, dt_s)
        p1, p2 = (
            (a11 * p1[0] + a12 * p2[0] + b1 * ref[0], a11 * p1[1] + a12 * p2[1] + b1 * ref[1],
             a11 * p1[2] + a12 * p2[2] + b1 * ref[2]),
            (a21 * p1[0] + a22 * p2[0] + b2 * ref[0], a21 * p1[1] + a22 * p2[1] + b2 * ref[1],
             a21 * p1[2] + a22 * p2[2] + b2 * ref[2]),
        )
    if v_ref is None:
        inv_eps = 1.0 / p.epsilon_s
        vdx, vdy, vdz = p2[0] * inv_eps, p2[1] * inv_eps, p2[2] * inv_eps

    # 3. e_p (14), alpha_bar (19), filter (17)
    pos = m.p_ned_m
    epx, epy, epz = pos[0] - ref[0], pos[1] - ref[1], pos[2] - ref[2]
    k1 = p.k1
    abx, aby, abz = -k1[0] * epx + vdx, -k1[1] * epy + vdy, -k1[2] * epz + vdz
    al = s.alpha_m_s
    zp = p.zeta_p_s
    if dt_s > 0.0:
        cx = 1.0 - math.exp(-dt_s / zp[0])
        cy = 1.0 - math.exp(-dt_s / zp[1])
        cz = 1.0 - math.exp(-dt_s / zp[2])
        al = (al[0] + cx * (abx - al[0]), al[1] + cy * (aby - al[1]), al[2] + cz * (abz - al[2]))
    if p.alpha_dot_measured:
        vel_ = m.v_ned_m_s
        a_r = m.a_ref_ned_m_s2
        adx = -k1[0] * (vel_[0] - vdx) + a_r[0]
        ady = -k1[1] * (vel_[1] - vdy) + a_r[1]
        adz = -k1[2] * (vel_[2] - vdz) + a_r[2]
    else:
        adx, ady, adz = (abx - al[0]) / zp[0], (aby - al[1]) / zp[1], (abz - al[2]) / zp[2]

    # 4. e_v (15), fuzzy basis (12), D_hat (28), f_bar_d (33)
    vel = m.v_ned_m_s
    evx, evy, evz = vel[0] - al[0], vel[1] - al[1], vel[2] - al[2]
    z = (epx, epy, epz, evx, evy, evz, 0.0, 0.0, g)
    if len(p.centers) > VECTOR_RULES:  # numpy pays off beyond a few dozen rules
        varpi = fuzzy_basis_np(z, p.centers, p.inv_width_sq)
        tvx, tvy, tvz = theta_dot_varpi_np(theta, varpi)
    else:
        varpi = fuzzy_basis(z, p.centers, p.inv_width_sq)
        tvx, tvy, tvz = theta_dot_varpi(theta, varpi)
    ke = p.k_eta
    if v_do is None:
        dhx, dhy, dhz = eta[0] + ke[0] * evx, eta[1] + ke[1] * evy, eta[2] + ke[2] * evz
    else:
        # (27)-(28) make D_hat a first-order filter, rate K_eta / m_o, of the residual
        # m_o v_dot - f - m_o g e3 - Theta^T varpi (eta_hat_dot + K_eta e_v_dot: the alpha terms
        # cancel).  Fed the *measured* velocity and the force acting when it was measured (a
        # predictor in front), and discretized exactly over the step: the eta form with inputs
        # held over a step as long as 1 / (K_eta / m_o) weighs the velocity increment up to 1.7x
        # (10 ms steps, Table II) and leaves part of K_eta alpha in D_hat (docs/px4-sitl.md).
        vp = s.v_do_prev_m_s
        t_do = m.t_do_s
        do_goal: Vec3 | None = None
        if t_do is not None and vp is not None and s.t_do_prev_s is not None:
            do_goal = s.eta_goal
            h_do = t_do - s.t_do_prev_s
            if h_do > 0.0:  # a new sample: the residual's mean over the interval it closes
                fx, fy, fz = m.force_do_n if m.force_do_n is not None else (0.0, 0.0, 0.0)
                do_goal = tuple(  # type: ignore[assignment]
                    m_o * (v_do[i] - vp[i]) / h_do - (fx, fy, fz)[i] - (tvx, tvy, tvz)[i]
                    - (m_o * g if i == 2 else 0.0) for i in range(3))
            else:  # the same sample: the goal holds
                v_do = vp
                t_do = s.t_do_prev_s
            if dt_s > 0.0:  # D_hat relaxes towards it step by step (no jump per sample)
                eta = tuple(do_goal[i] + (eta[i] - do_goal[i]) * math.exp(-ke[i] / m_o * dt_s)  # type: ignore[assignment]
                            for i in range(3))
        elif vp is not None and dt_s > 0.0:
            g_prev = s.eta_goal
            eta = tuple(  # type: ignore[assignment]
                g_prev[i] + m_o * (v_do[i] - vp[i]) / dt_s
                + (eta[i] - g_prev[i] - m_o * (v_do[i] - vp[i]) / dt_s)
                * math.exp(-ke[i] / m_o * dt_s)
                for i in range(3))
        elif vp is None:  # first step in this form: D_hat(0) as init_state set it
            eta = tuple(eta[i] + ke[i] * (v_do[i] - al[i]) for i in range(3))  # type: ignore[assignment]
        dhx, dhy, dhz = eta
    k2 = p.k2
    fbx = -k2[0] * evx - epx + m_o * adx - tvx - dhx
    fby = -k2[1] * evy - epy + m_o * ady - tvy - dhy
    fbz = -k2[2] * evz - epz - m_o * (g - adz) - tvz - dhz
    if p.min_lift_n > 0.0 and -fbz < p.min_lift_n:
        fbz = -p.min_lift_n
    if p.tilt_max_rad > 0.0:
        h_max = -fbz * math.tan(p.tilt_max_rad) if fbz < 0.0 else 0.0
        h = math.sqrt(fbx * fbx + fby * fby)
        if h > h_max:
            c_h = h_max / h
            fbx, fby = fbx * c_h, fby * c_h

    # 5. filter (31), thrust direction (6) and its derivative
    fd = s.f_d_n
    zv = p.zeta_v_s
    if dt_s > 0.0:
        cx = 1.0 - math.exp(-dt_s / zv[0])
        cy = 1.0 - math.exp(-dt_s / zv[1])
        cz = 1.0 - math.exp(-dt_s / zv[2])
        fd = (fd[0] + cx * (fbx - fd[0]), fd[1] + cy * (fby - fd[1]), fd[2] + cz * (fbz - fd[2]))
    fdx_dot, fdy_dot, fdz_dot = (fbx - fd[0]) / zv[0], (fby - fd[1]) / zv[1], (fbz - fd[2]) / zv[2]
    t_d = math.sqrt(fd[0] * fd[0] + fd[1] * fd[1] + fd[2] * fd[2])
    r = m.r_body_to_ned
    r3x, r3y, r3z = r[2], r[5], r[8]
    if t_d > 1e-9:
        inv_td = 1.0 / t_d
        rdx, rdy, rdz = -fd[0] * inv_td, -fd[1] * inv_td, -fd[2] * inv_td
        proj = rdx * fdx_dot + rdy * fdy_dot + rdz * fdz_dot
        rddx = -(fdx_dot - rdx * proj) * inv_td
        rddy = -(fdy_dot - rdy * proj) * inv_td
        rddz = -(fdz_dot - rdz * proj) * inv_td
    else:  # no force asked for: keep the current thrust axis, no feed-forward
        rdx, rdy, rdz = r3x, r3y, r3z
        rddx = rddy = rddz = 0.0

    # 6. thrust magnitude from (5): T = T_d r3^T r3d
    cos_err = r3x * rdx + r3y * rdy + r3z * rdz
    thrust = t_d * cos_err
    if p.thrust_max_n > 0.0:
        thrust = 0.0 if thrust < 0.0 else (p.thrust_max_n if thrust > p.thrust_max_n else thrust)

    # 7. body-rate law (37): diag(1,1,0)[R^T S(r3d) r3d_dot + w_r/k_r S(e3) R^T r3d
    #    + T_d/k_r S(e3) R^T e_v] + Omega_hat_3 e3, with S(e3) x = (-x_2, x_1, 0)
    cx_ = rdy * rddz - rdz * rddy
    cy_ = rdz * rddx - rdx * rddz
    cz_ = rdx * rddy - rdy * rddx
    # R^T x components 1 and 2 (body x, y): (R^T x)_j = sum_i R[i][j] x_i
    ff_x = r[0] * cx_ + r[3] * cy_ + r[6] * cz_
    ff_y = r[1] * cx_ + r[4] * cy_ + r[7] * cz_
    bd_x = r[0] * rdx + r[3] * rdy + r[6] * rdz
    bd_y = r[1] * rdx + r[4] * rdy + r[7] * rdz
    bv_x = r[0] * evx + r[3] * evy + r[6] * evz
    bv_y = r[1] * evx + r[4] * evy + r[7] * evz
    kw = p.w_r / p.k_r
    kt = t_d / p.k_r
    omx = ff_x - kw * bd_y - kt * bv_y
    omy = ff_y + kw * bd_x + kt * bv_x
    yaw_err = p.yaw_ref_rad - math.atan2(r[3], r[0])
    yaw_err = (yaw_err + math.pi) % (2.0 * math.pi) - math.pi
    omz = p.k_yaw_1_s * yaw_err
    lim = p.rate_max_rad_s
    if lim > 0.0:
        omx, omy, omz = _clamp(omx, lim), _clamp(omy, lim), _clamp(omz, lim)

    omega_raw = (omx, omy, omz)
    if p.omega_filter_hz > 0.0 and s.t_last_tx_s is not None and dt_s > 0.0:
        c_f = 1.0 - math.exp(-2.0 * math.pi * p.omega_filter_hz * dt_s)
        of = s.omega_hat_lpf_rad_s
        omx, omy, omz = of[0] + c_f * (omx - of[0]), of[1] + c_f * (omy - of[1]), of[2] + c_f * (omz - of[2])
    elif p.omega_filter_hz > 0.0 and s.t_last_tx_s is not None:
        omx, omy, omz = s.omega_hat_lpf_rad_s

    # 8. trigger (36) on b = Omega_held - Omega_hat, and the transmission policy
    oh = s.omega_held_rad_s
    bx, by, bz = oh[0] - omx, oh[1] - omy, oh[2] - omz
    tp = p.trigger
    s_sq = 1.0 - cos_err * cos_err  # ||S(r3) r3d||^2 for unit vectors
    value = (bx * bx + by * by + bz * bz) * (
        tp.theta1 * (epx * epx + epy * epy + epz * epz)
        + tp.theta2 * (evx * evx + evy * evy + evz * evz)
        + tp.theta3 * (s_sq if s_sq > 0.0 else 0.0)
        + tp.y
    )
    # the thrust term only exists because thrust is held; with continuous thrust it is void
    thrust_err = abs(thrust - s.thrust_held_n) if p.thrust_hold else 0.0
    cause = decide(tp, t_s, s.t_last_tx_s, value, thrust_err)
    finite = math.isfinite(thrust) and math.isfinite(omx) and math.isfinite(omy) \
        and math.isfinite(omz)
    om_rate = s.omega_hat_rate_rad_s2
    if p.rate_lead_s > 0.0:
        if s.t_last_tx_s is None:
            om_rate = (0.0, 0.0, 0.0)
        elif dt_s > 0.0:
            c = 1.0 - math.exp(-2.0 * math.pi * p.rate_lead_filter_hz * dt_s)
            op = s.omega_hat_prev_rad_s
            om_rate = (om_rate[0] + c * ((omx - op[0]) / dt_s - om_rate[0]),
                       om_rate[1] + c * ((omy - op[1]) / dt_s - om_rate[1]),
                       om_rate[2] + c * ((omz - op[2]) / dt_s - om_rate[2]))
    if cause and finite:
        if p.rate_lead_s > 0.0:
            k = p.rate_lead_s
            omega_held = (_clamp(omx + k * om_rate[0], lim), _clamp(omy + k * om_rate[1], lim),
                          _clamp(omz + k * om_rate[2], lim))
        else:
            omega_held = (omx, omy, omz)
        thrust_held = thrust
        t_last = t_s
    else:  # a non-finite command is never transmitted: hold the last one
        cause = ""
        omega_held = oh
        thrust_held = s.thrust_held_n
        t_last = s.t_last_tx_s
    thrust_applied = thrust_held if (p.thrust_hold or not finite) else thrust

    # Inputs of (27) and (34) held over the next step; (27) uses the force actually applied.
    if v_do is None:
        fax, fay, faz = -thrust_applied * r3x, -thrust_applied * r3y, -thrust_applied * r3z
        eta_goal = (
            -(fax - m_o * adx + tvx + ke[0] * evx),
            -(fay - m_o * ady + tvy + ke[1] * evy),
            -(faz + m_o * (g - adz) + tvz + ke[2] * evz),
        )
    else:  # the residual's known part at the measurement instant, for the next step
        fax, fay, faz = m.force_do_n if m.force_do_n is not None else (
            -thrust_applied * r3x, -thrust_applied * r3y, -thrust_applied * r3z)
        eta_goal = (-(fax + tvx), -(fay + tvy), -(faz + m_o * g + tvz))
        if do_goal is not None:  # once per sample (Measurement.t_do_s): keep the interval's
            eta_goal = do_goal
    e_v = (evx, evy, evz)
    new_state = ControllerState(
        t_s, ObserverState(p1, p2), al, fd, eta, theta, varpi, e_v, eta_goal,
        omega_held, thrust_held, t_last, (omx, omy, omz), om_rate, v_do,
        t_do if v_do is not None else None, (omx, omy, omz),
    )
    out = StepOutput(
        bool(cause), cause, thrust_applied, omega_held, thrust, omega_raw, value,
        (vdx, vdy, vdz), (epx, epy, epz), e_v, (dhx, dhy, dhz), (tvx, tvy, tvz), (rdx, rdy, rdz),
    )
    return new_state, out
