"""The paper's figure set (Figs 2-8 / 9-15) from a run's time series, as PNG files.

Used by ``companion simulate --out`` and by replay of recorded flights: every function takes
plain arrays, so any source of time series can draw them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

NED_AXES = ("x (N)", "y (E)", "z (D)")  # inertial NED components: positions, errors, forces
FRD_RATE_AXES = ("roll rate (x FRD)", "pitch rate (y FRD)", "yaw rate (z FRD)")  # body rates
AXES = NED_AXES  # kept for callers of the old name

# What the disturbance observer (27)-(28) estimates.  (24) leaves to D_hat whatever the fuzzy
# term Theta_hat^T varpi (23) does not take of the lumped term m d + dm (g e3 - v_dot) of (22)
# (dm = m - m_o, the unknown mass share).  From (1b), m d + dm (g e3 - v_dot)
# = m_o d + (m_o / m - 1) f, with f = -T r3 the thrust force (2): with a 15 % mass error that
# is about 0.8 N on z in hover, which D_hat carries while Theta_hat^T varpi is small.
D_ESTIMATED_LABEL = r"$D$ that $\hat D$ estimates: $m_o d + (m_o/m - 1) f - \hat\Theta^T\varpi$"
D_LUMPED_LABEL = (r"$m_o d + (m_o/m - 1) f$: external + mass mismatch "
                  r"($\hat\Theta^T\varpi$ not recorded)")
D_EXTERNAL_LABEL = r"external only, $m d$ (41)"


def compound_disturbance_n(d_ned_m_s2: np.ndarray, f_ned_n: np.ndarray, mass_kg: np.ndarray | float,
                           m_o_kg: float, varpi_theta_n: np.ndarray | None = None) -> np.ndarray:
    """The disturbance D_hat estimates, N, shape (n, 3), from the plant's truth.

    ``d_ned_m_s2`` the true disturbance acceleration d of (1b), ``f_ned_n`` the applied thrust
    force f = -T r3 (2), ``mass_kg`` the true mass m (scalar or (n,)), ``m_o_kg`` the
    controller's nominal mass; ``varpi_theta_n`` the fuzzy term Theta_hat^T varpi (23) when it
    is known: without it the result is the lumped term it and D_hat share.
    """
    m = np.asarray(mass_kg, dtype=float).reshape(-1, 1) if np.ndim(mass_kg) else float(mass_kg)
    out = m_o_kg * np.asarray(d_ned_m_s2, float) + (m_o_kg / m - 1.0) * np.asarray(f_ned_n, float)
    if varpi_theta_n is not None:
        out = out - np.asarray(varpi_theta_n, float)
    return out


@dataclass(frozen=True, slots=True)
class Series:
    """What the figures need; arrays are (n,) or (n, 3).

    ``d_true_n`` is what D_hat is drawn against (None on real flights), described by
    ``d_true_label``; ``d_external_n`` optionally the external part m d alone, drawn beside it.
    """

    t_s: np.ndarray
    p_ned_m: np.ndarray
    p_d_ned_m: np.ndarray
    e_p_m: np.ndarray
    thrust_n: np.ndarray
    omega_frd_rad_s: np.ndarray
    theta_norm: np.ndarray
    d_hat_n: np.ndarray
    d_true_n: np.ndarray | None
    tx_t_s: np.ndarray
    d_true_label: str = D_ESTIMATED_LABEL
    d_external_n: np.ndarray | None = None


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _three(t: np.ndarray, y: np.ndarray, ylabel: str, title: str,
           names: tuple[str, str, str] = NED_AXES) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for i in range(3):
        ax.plot(t, y[:, i], lw=0.9, label=names[i])
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def fig_path_3d(s: Series, label: str) -> plt.Figure:
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*s.p_d_ned_m.T, "--", lw=1.0, label="reference $p_d$")
    ax.plot(*s.p_ned_m.T, lw=1.0, label="vehicle $p$")
    for arr, c in ((s.p_d_ned_m, "C0"), (s.p_ned_m, "C1")):
        ax.scatter(*arr[0], marker="o", color=c)
        ax.scatter(*arr[-1], marker="*", s=60, color=c)
    ax.set_xlabel("x N (m)")
    ax.set_ylabel("y E (m)")
    ax.set_zlabel("z D (m)")
    ax.set_title(f"{label}: reference vs actual path (Figs 2/9)")
    ax.legend(fontsize=8)
    return fig


def fig_ep(s: Series, label: str) -> plt.Figure:
    return _three(s.t_s, s.e_p_m, "$e_p$ (m, NED)", f"{label}: tracking error $e_p$ (Figs 3/10)")


def fig_thrust(s: Series, label: str) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(s.t_s, s.thrust_n, lw=0.9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("T (N)")
    ax.set_title(f"{label}: applied thrust T (Figs 4/11)")
    ax.grid(alpha=0.3)
    return fig


def fig_omega(s: Series, label: str) -> plt.Figure:
    """Body rates Omega of (1c), FRD body frame: roll, pitch, yaw rate (not N/E/D)."""
    return _three(s.t_s, s.omega_frd_rad_s, r"$\Omega$ (rad/s, FRD body)",
                  rf"{label}: applied body rates $\Omega$ (Figs 5/12)", FRD_RATE_AXES)


def fig_theta_norm(s: Series, label: str) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(s.t_s, s.theta_norm, lw=0.9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\|\hat\Theta\|$")
    ax.set_title(f"{label}: norm of the fuzzy weights (Figs 6/13)")
    ax.grid(alpha=0.3)
    return fig


def fig_disturbance(s: Series, label: str) -> plt.Figure:
    """D_hat against the quantity it estimates (like with like), and m d alone when known."""
    fig, axs = plt.subplots(3, 1, figsize=(7, 6.4), sharex=True)
    for i in range(3):
        if s.d_external_n is not None:
            axs[i].plot(s.t_s, s.d_external_n[:, i], "--", lw=0.7, color="0.55",
                        label=D_EXTERNAL_LABEL)
        if s.d_true_n is not None:
            axs[i].plot(s.t_s, s.d_true_n[:, i], lw=0.8, color="C0", label=s.d_true_label)
        axs[i].plot(s.t_s, s.d_hat_n[:, i], lw=0.8, color="C1", label=r"$\hat D$ (28)")
        axs[i].set_ylabel(f"{NED_AXES[i]} (N)")
        axs[i].grid(alpha=0.3)
    axs[0].legend(fontsize=7, loc="upper right")
    axs[0].set_title(rf"{label}: $\hat D$ and what it estimates (Figs 7/14)", fontsize=10)
    axs[-1].set_xlabel("t (s)")
    return fig


def fig_intervals(s: Series, label: str) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(7, 3.6))
    if len(s.tx_t_s) > 1:
        ax.stem(s.tx_t_s[1:], np.diff(s.tx_t_s), markerfmt=".", basefmt=" ")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$t_{k+1} - t_k$ (s)")
    ax.set_title(f"{label}: consecutive inter-event intervals (Figs 8/15)")
    ax.grid(alpha=0.3)
    return fig


FIGURES = (("fig_path_3d.png", fig_path_3d), ("fig_ep.png", fig_ep),
           ("fig_thrust.png", fig_thrust), ("fig_omega.png", fig_omega),
           ("fig_theta_norm.png", fig_theta_norm), ("fig_disturbance.png", fig_disturbance),
           ("fig_intervals.png", fig_intervals))


def write_figures(s: Series, out: Path, label: str) -> list[Path]:
    """Write the seven figures into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    return [_save(build(s, label), out / name) for name, build in FIGURES]
