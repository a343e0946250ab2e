"""The mock's ground truth beside a recorded flight, as the disturbance figure needs it.

The disturbance observer (27)-(28) estimates what (24) leaves to it: m_o d + (m_o/m - 1) f
minus the fuzzy term (see :func:`companion.plots.compound_disturbance_n`), not the external
m d alone.  Drawing D_hat against m d made it look about 0.8 N off on z for Case 2's 15 % mass
error.  Here: the truth's d, thrust force and mass at the flight's step times, the m_o of the
flight's config from its sidecar, and the quantity to draw beside D_hat, with its label.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from companion.flightlog.sidecar import Sidecar
from companion.frames import rotation_from_q_wxyz


def truth_at_steps(truth: Path, t_s: np.ndarray) -> tuple[dict[str, np.ndarray] | None, str]:
    """The mock's truth at the step times: ``d`` (n, 3) m/s^2, ``f`` = -T r3 (n, 3) N, the
    thrust force (2) (NaN where a state lacks attitude or thrust), and ``m`` (n,) kg; or None
    and why."""
    t_list, d_list, f_list, m_list = [], [], [], []
    try:
        with truth.open(encoding="utf-8") as fh:
            for line in fh:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if rec.get("kind") != "state" or rec.get("d_ned_m_s2") is None:
                    continue
                tb = rec.get("time_boot_ms")
                t_list.append(tb / 1e3 if tb is not None else rec["t_s"])
                d_list.append(np.asarray(rec["d_ned_m_s2"], dtype=float))
                if rec.get("q_wxyz") is not None and rec.get("thrust_n") is not None:
                    r = rotation_from_q_wxyz(tuple(float(c) for c in rec["q_wxyz"]))  # type: ignore[arg-type]
                    f_list.append(-float(rec["thrust_n"]) * np.asarray((r[2], r[5], r[8])))  # -T R e3
                else:
                    f_list.append(np.full(3, np.nan))
                m_list.append(float(rec["mass_kg"]))
    except (OSError, KeyError, TypeError, ValueError) as exc:
        return None, f"truth file {truth.name} unreadable ({exc})"
    if len(t_list) < 2:
        return None, f"truth file {truth.name} has no disturbance states"
    tt = np.asarray(t_list)
    if t_s.size == 0 or t_s.max() < tt[0] or t_s.min() > tt[-1]:
        return None, f"truth file {truth.name} does not overlap the steps' time"

    def at(a: np.ndarray) -> np.ndarray:
        if a.ndim == 1:
            return np.interp(t_s, tt, a)
        return np.column_stack([np.interp(t_s, tt, a[:, i]) for i in range(a.shape[1])])

    return {"d": at(np.vstack(d_list)), "f": at(np.vstack(f_list)), "m": at(np.asarray(m_list))}, ""


def nominal_mass_kg(side: Sidecar | None) -> float | None:
    """m_o the flight's controller used, from the sidecar's ``flight_start`` record."""
    for rec in side.others if side is not None else ():
        if rec.get("kind") == "flight_start":
            try:
                m_o = float(rec["config"]["vehicle"]["nominal_mass_kg"])  # type: ignore[index]
            except (KeyError, TypeError, ValueError):
                return None
            return m_o if m_o > 0 else None
    return None


def replay_disturbance(truth: dict[str, np.ndarray], m_o_kg: float | None,
                       varpi_theta_n: np.ndarray | None
                       ) -> tuple[np.ndarray, np.ndarray | None, str, str]:
    """(what D_hat is drawn against, m d alone or None, its legend label, the summary's note).

    Like with like: D_hat estimates m_o d + (m_o/m - 1) f - Theta_hat^T varpi (see
    :data:`companion.plots.D_ESTIMATED_LABEL`), not m d alone; NaN at steps that lack the fuzzy
    term (spool-up), and without it in any step record, the lumped term it shares with D_hat;
    without m_o (or thrust and attitude in the truth), only m d.
    """
    from companion.plots import (
        D_ESTIMATED_LABEL,
        D_EXTERNAL_LABEL,
        D_LUMPED_LABEL,
        compound_disturbance_n,
    )

    external = truth["d"] * truth["m"][:, None]
    if m_o_kg is None or np.isnan(truth["f"]).any():
        why = "no m_o in the sidecar" if m_o_kg is None else "no thrust or attitude in the truth"
        return external, None, D_EXTERNAL_LABEL, f"true D = m d only ({why})"
    d = compound_disturbance_n(truth["d"], truth["f"], truth["m"], m_o_kg, varpi_theta_n)
    if varpi_theta_n is None:
        return d, external, D_LUMPED_LABEL, (f"true m_o d + (m_o/m - 1) f, m_o = {m_o_kg:g} kg; "
                                             "the fuzzy term was not recorded")
    return d, external, D_ESTIMATED_LABEL, f"true D = m_o d + (m_o/m - 1) f - fuzzy term, m_o = {m_o_kg:g} kg"
