"""Write a simulation's figures and time series (``companion simulate --out DIR``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from companion.plots import Series, write_figures
from companion.sim.runner import SimResult


def series_of(res: SimResult) -> Series:
    return Series(
        t_s=res.t_s, p_ned_m=res.p_ned_m, p_d_ned_m=res.p_d_ned_m, e_p_m=res.e_p_m,
        thrust_n=res.thrust_n, omega_frd_rad_s=res.omega_frd_rad_s, theta_norm=res.theta_norm,
        d_hat_n=res.d_hat_n, d_true_n=res.d_true_n, tx_t_s=res.tx_t_s,
    )


def write_csv(res: SimResult, out: Path) -> list[Path]:
    """timeseries.csv (one row per control step) and transmissions.csv (one row per setpoint)."""
    out.mkdir(parents=True, exist_ok=True)
    cols: list[tuple[str, np.ndarray]] = [("t_s", res.t_s)]
    for name, arr in (("p_ned_m", res.p_ned_m), ("p_d_ned_m", res.p_d_ned_m),
                      ("p_ref_ned_m", res.p_ref_ned_m), ("p_ref_dot_hat_m_s", res.p_ref_dot_hat_m_s),
                      ("e_p_m", res.e_p_m), ("omega_frd_rad_s", res.omega_frd_rad_s),
                      ("omega_hat_rad_s", res.omega_hat_rad_s), ("d_hat_n", res.d_hat_n),
                      ("d_true_n", res.d_true_n)):
        for i, ax in enumerate("xyz"):
            cols.append((f"{name}_{ax}", arr[:, i]))
    for name, arr in (("thrust_n", res.thrust_n), ("thrust_cmd_n", res.thrust_cmd_n),
                      ("theta_norm", res.theta_norm), ("r3_dot_r3d", res.r3_dot_r3d),
                      ("trigger_value", res.trigger_value)):
        cols.append((name, arr))
    data = np.column_stack([c[1] for c in cols])
    ts = out / "timeseries.csv"
    np.savetxt(ts, data, delimiter=",", header=",".join(c[0] for c in cols), comments="",
               fmt="%.9g")
    tx = out / "transmissions.csv"
    with tx.open("w", encoding="utf-8") as fh:
        fh.write("t_s,cause\n")
        for t, c in zip(res.tx_t_s, res.tx_cause):
            fh.write(f"{t:.6f},{c}\n")
    return [ts, tx]


def write_outputs(res: SimResult, out: Path, label: str) -> list[Path]:
    return write_figures(series_of(res), out, label) + write_csv(res, out)
