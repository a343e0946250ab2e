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

AXES = ("x (N)", "y (E)", "z (D)")


@dataclass(frozen=True, slots=True)
class Series:
    """What the figures need; arrays are (n,) or (n, 3); d_true_n may be None (real flights)."""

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


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _three(t: np.ndarray, y: np.ndarray, ylabel: str, title: str) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for i in range(3):
        ax.plot(t, y[:, i], lw=0.9, label=AXES[i])
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def write_figures(s: Series, out: Path, label: str) -> list[Path]:
    """Write the seven figures into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []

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
    paths.append(_save(fig, out / "fig_path_3d.png"))

    paths.append(_save(_three(s.t_s, s.e_p_m, "$e_p$ (m)",
                              f"{label}: tracking error $e_p$ (Figs 3/10)"), out / "fig_ep.png"))

    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(s.t_s, s.thrust_n, lw=0.9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("T (N)")
    ax.set_title(f"{label}: applied thrust T (Figs 4/11)")
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "fig_thrust.png"))

    paths.append(_save(_three(s.t_s, s.omega_frd_rad_s, r"$\Omega$ (rad/s, FRD)",
                              rf"{label}: applied body rates $\Omega$ (Figs 5/12)"),
                       out / "fig_omega.png"))

    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(s.t_s, s.theta_norm, lw=0.9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\|\hat\Theta\|$")
    ax.set_title(f"{label}: norm of the fuzzy weights (Figs 6/13)")
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "fig_theta_norm.png"))

    fig, axs = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    for i in range(3):
        if s.d_true_n is not None:
            axs[i].plot(s.t_s, s.d_true_n[:, i], lw=0.8, label="true $D$")
        axs[i].plot(s.t_s, s.d_hat_n[:, i], lw=0.8, label=r"$\hat D$")
        axs[i].set_ylabel(f"{AXES[i]} (N)")
        axs[i].grid(alpha=0.3)
    axs[0].legend(fontsize=8, loc="upper right")
    axs[0].set_title(f"{label}: disturbance estimate vs compound disturbance (Figs 7/14)")
    axs[-1].set_xlabel("t (s)")
    paths.append(_save(fig, out / "fig_disturbance.png"))

    fig, ax = plt.subplots(figsize=(7, 3.6))
    if len(s.tx_t_s) > 1:
        ax.stem(s.tx_t_s[1:], np.diff(s.tx_t_s), markerfmt=".", basefmt=" ")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$t_{k+1} - t_k$ (s)")
    ax.set_title(f"{label}: consecutive inter-event intervals (Figs 8/15)")
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "fig_intervals.png"))
    return paths
