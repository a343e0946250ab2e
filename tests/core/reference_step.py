"""An independent, literal numpy transcription of the paper's equations, to check the fused
scalar step of ``companion.core.controller`` against.  Written from the paper, with S(.)
matrices and no algebraic shortcuts; slow on purpose.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

E3 = np.array([0.0, 0.0, 1.0])


def S(a: np.ndarray) -> np.ndarray:  # noqa: N802 - the paper's name
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def basis_literal(z: np.ndarray, centers: np.ndarray, width_sq: float) -> np.ndarray:
    """(11)-(12) as printed: products of memberships, normalized."""
    mu = np.exp(-((z[None, :] - centers[:, None]) ** 2) / width_sq)  # (l, n)
    strength = np.prod(mu, axis=1)
    return strength / strength.sum()


class ReferenceController:
    """State kept as numpy arrays; the same step order as the fused implementation."""

    def __init__(self, p, init):  # p: ControllerParams, init: ControllerState
        self.p = p
        self.pi1 = np.array(init.obs.pi1_m)
        self.pi2 = np.array(init.obs.pi2_m)
        self.alpha = np.array(init.alpha_m_s)
        self.f_d = np.array(init.f_d_n)
        self.eta = np.array(init.eta_hat)
        self.theta = np.array(init.theta).reshape(-1, 3)  # (l, 3)
        self.varpi_held = np.array(init.varpi_held)
        self.e_v_held = np.array(init.e_v_held)
        self.f_applied = None
        self.alpha_dot_held = None
        self.omega_held = np.array(init.omega_held_rad_s)

    def step(self, m, dt, omega_held, thrust_applied_prev):
        p = self.p
        m_o, g = p.m_o_kg, p.g_m_s2
        K_eta = np.diag(p.k_eta)
        gamma = p.gamma
        if dt > 0:
            # (27): eta_hat_dot = -K_eta/m_o (f + m_o (g e3 - alpha_dot) + Theta^T varpi + D_hat),
            # D_hat = eta_hat + K_eta e_v, integrated exactly with the other inputs held
            u = self.f_applied + m_o * (g * E3 - self.alpha_dot_held) \
                + self.theta_varpi_held + K_eta @ self.e_v_held
            a = np.array(p.k_eta) / m_o
            self.eta = -u + (self.eta + u) * np.exp(-a * dt)
            # (34): Theta_i_dot = sign Gamma varpi e_v,i - Gamma sigma Theta_i
            decay = np.exp(-gamma * p.sigma * dt)
            self.theta = self.theta * decay + p.law_sign * (1 - decay) / p.sigma * np.outer(
                self.varpi_held, self.e_v_held)
        # (20), exact ZOH
        if dt > 0:
            A = np.array([[0, 1 / p.epsilon_s], [-1 / p.epsilon_s, -p.lambda1 / p.epsilon_s]])
            B = np.array([0, 1 / p.epsilon_s])
            M = expm(np.block([[A, B[:, None]], [np.zeros((1, 3))]]) * dt)
            X = np.vstack([self.pi1, self.pi2])  # (2, 3)
            X = M[:2, :2] @ X + np.outer(M[:2, 2], np.array(m.p_ref_ned_m))
            self.pi1, self.pi2 = X[0], X[1]
        pd_dot_hat = self.pi2 / p.epsilon_s
        pos, vel = np.array(m.p_ned_m), np.array(m.v_ned_m_s)
        R = np.array(m.r_body_to_ned).reshape(3, 3)
        e_p = pos - np.array(m.p_ref_ned_m)  # (14)
        alpha_bar = -np.diag(p.k1) @ e_p + pd_dot_hat  # (19)
        zp = np.array(p.zeta_p_s)
        self.alpha = alpha_bar + (self.alpha - alpha_bar) * np.exp(-dt / zp)  # (17)
        alpha_dot = (alpha_bar - self.alpha) / zp
        e_v = vel - self.alpha  # (15)
        Z = np.concatenate([e_p, e_v, g * E3])
        varpi = basis_literal(Z, np.array(p.centers), 1.0 / p.inv_width_sq)  # (12)
        tv = self.theta.T @ varpi  # (13)
        D_hat = self.eta + K_eta @ e_v  # (28)
        f_bar = -np.diag(p.k2) @ e_v - e_p - m_o * (g * E3 - alpha_dot) - tv - D_hat  # (33)
        zv = np.array(p.zeta_v_s)
        self.f_d = f_bar + (self.f_d - f_bar) * np.exp(-dt / zv)  # (31)
        f_d_dot = (f_bar - self.f_d) / zv
        T_d = np.linalg.norm(self.f_d)
        r3d = -self.f_d / T_d  # (6)
        r3d_dot = -(np.eye(3) - np.outer(r3d, r3d)) @ f_d_dot / T_d
        r3 = R @ E3  # (3)
        T = T_d * r3 @ r3d  # from (5)
        bracket = R.T @ S(r3d) @ r3d_dot + p.w_r / p.k_r * S(E3) @ R.T @ r3d \
            + T_d / p.k_r * S(E3) @ R.T @ e_v
        omega_hat = -S(E3) @ S(E3) @ bracket  # (37), third component replaced below
        yaw_err = (p.yaw_ref_rad - np.arctan2(R[1, 0], R[0, 0]) + np.pi) % (2 * np.pi) - np.pi
        omega_hat[2] = p.k_yaw_1_s * yaw_err
        b = np.array(omega_held) - omega_hat
        tp = p.trigger
        value = b @ b * (tp.theta1 * e_p @ e_p + tp.theta2 * e_v @ e_v
                         + tp.theta3 * np.linalg.norm(S(r3) @ r3d) ** 2 + tp.y)  # (36b)
        self.varpi_held, self.e_v_held = varpi, e_v
        self.alpha_dot_held, self.theta_varpi_held = alpha_dot, tv
        return dict(T=T, omega_hat=omega_hat, value=value, e_p=e_p, e_v=e_v, D_hat=D_hat,
                    r3d=r3d, pd_dot_hat=pd_dot_hat, r3=r3)

    def set_applied(self, thrust_applied, r3):
        self.f_applied = -thrust_applied * r3
