"""From a recorded flight (:class:`~companion.identify.flightdata.FlightData`) to the vehicle's
identified values: per-axis rate delay and lag, hover thrust, thrust-to-acceleration scale.

Pure (arrays in, a result out).  Steps:

1. one clock: every state sample carries the autopilot's ``time_boot_ms``; every sent
   SET_ATTITUDE_TARGET gets an autopilot time from its send stamp through
   :func:`~companion.identify.fit.autopilot_time` (the delay's definition is there);
2. when our setpoints were in effect: between two autopilot HEARTBEATs that both say armed
   and OFFBOARD (PX4 main mode 6), not on the ground (EXTENDED_SYS_STATE "in air" on both
   sides when the flight has it, and at least ``min_height_m`` above the ground level seen
   before arming), between two setpoints at most ``max_hold_s`` apart; the first
   ``warmup_s`` of each such stretch is not fitted (the lag's state starts unknown), nor are
   samples tilted beyond ``max_tilt_deg`` or within ``saturation_hold_s`` after a thrust command
   at its bound (the linear models do not hold there: a violent flight is no identification);
3. body rates: :func:`~companion.identify.fit.fit_delay_lag` of the measured rate
   (ATTITUDE_QUATERNION / ATTITUDE rollspeed, pitchspeed, yawspeed) against the commanded
   body rate, per axis;
4. thrust: the vertical acceleration a_up = -d/dt v_z (LOCAL_POSITION_NED), smoothed, against
   the commanded normalized thrust u, model a_up = k cos(tilt) lag(u)(t - D) + c.  The
   thrust that holds altitude (level) is ``hover_thrust_norm = -c / k``.

Definitions of the thrust figures (a thrust curve linear through zero, as SIH and the mock):

* ``accel_per_norm_m_s2 = g / hover_thrust_norm``: the acceleration per unit normalized thrust
  that makes hover consistent; ``accel_slope_m_s2`` is the fitted local slope ``k`` (equal to
  it for a linear curve through zero; the two differ when the curve is not);
* ``thrust_scale_n = nominal_mass_kg * accel_per_norm_m_s2``: the newtons at normalized
  thrust 1 that make the controller's nominal mass m_o consistent with the vehicle (the
  controller asks for m_o g in hover and sends m_o g / thrust_scale_n = hover_thrust_norm):
  the value of ``[vehicle] thrust_max_n`` for a config with that m_o.

``rate_delay_s`` / ``rate_tau_s`` of the profile are the means over roll and pitch (the axes
the position loop flies through), weighted by 1 / NRMSE^2 of their fits (on PX4 SIH the roll
rate is twice as noisy in hover as the pitch rate); yaw is reported on its own.  A fit on a search bound, with a
gain outside [0.5, 2] or R^2 below 0.5 is no estimate (its axis goes to ``errors``), nor are roll
and pitch when they disagree (delays apart by more than 30 % of D + tau, lags by 50 %): then
the loop was not steady during the flight (seen on a host loaded 3x beyond its cores, where PX4
applied setpoints hundreds of milliseconds late).  The thrust channel's delay and
lag are rougher (the hover law fights the thrust doublets in closed loop, and drag is not in the
model): ``thrust_lag_identified`` says whether they are consistent enough to be used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.identify.fit import (
    DelayLagFit,
    Grid,
    IdentificationError,
    autopilot_time,
    fit_delay_lag,
    hold_on_grid,
    reboot_free,
    smooth,
    smoothed_derivative,
)
from companion.identify.flightdata import FlightData

PX4_MAIN_MODE_OFFBOARD = 6
MAV_LANDED_STATE_IN_AIR = 2
AXES = ("roll", "pitch", "yaw")
THRUST_MIN_R2 = 0.6  # the thrust lag is written to a profile only from a fit this good
MIN_RATE_GAIN, MAX_RATE_GAIN = 0.5, 2.0  # a body-rate fit's gain outside: no estimate
MIN_RATE_R2 = 0.5  # a body-rate fit explaining less of the response: no estimate


@dataclass(frozen=True, slots=True)
class AnalysisOptions:
    """Settings of the analysis (times are autopilot seconds)."""

    gravity_m_s2: float = 9.81  # g
    nominal_mass_kg: float = 0.0  # m_o of the config the profile is for (0: no thrust_scale_n)
    min_height_m: float = 0.3  # fit only this far above the ground level seen before arming, m
    max_tilt_deg: float = 30.0  # samples tilted more are not fitted, deg
    thrust_bound: float = 0.02  # a commanded thrust this close to 0 or 1 is saturated
    saturation_hold_s: float = 0.5  # samples this long after a saturated command are not fitted, s
    max_hold_s: float = 0.6  # setpoints further apart than this: not in effect in between, s
    warmup_s: float = 0.5  # first part of each stretch in effect not fitted, s
    min_rate_std_rad_s: float = 0.03  # less std of the commanded rate: no excitation, rad/s
    min_thrust_std: float = 0.003  # less std of the commanded normalized thrust: no excitation
    accel_smooth_s: float = 0.04  # moving-average width of the acceleration smoothing (twice), s
    max_delay_s: float = 0.3  # largest delay searched, s
    max_tau_s: float = 0.5  # largest lag searched, s


def analyze(data: FlightData, opt: AnalysisOptions = AnalysisOptions()) -> dict[str, Any]:
    """Identify the vehicle from one flight; see the module docstring.

    Returns a JSON-ready dict with ``rate_delay_s``, ``rate_tau_s``, ``hover_thrust_norm``,
    ``thrust_scale_n`` (None without a nominal mass), ``accel_per_norm_m_s2``, ``thrust_delay_s``,
    ``thrust_tau_s``, ``axes`` (per-axis fits and quality), ``thrust`` (its fit), ``errors``
    (per quantity that could not be identified, one line each), ``clock`` and ``windows``.
    Raises IdentificationError when nothing at all can be fitted.
    """
    state_wall = np.concatenate([data.att_wall_s, data.pos_wall_s])
    state_boot = np.concatenate([data.att_boot_s, data.pos_boot_s])
    order = np.argsort(state_wall, kind="stable")
    state_wall, state_boot = state_wall[order], state_boot[order]
    alive = reboot_free(state_boot)
    state_wall, state_boot = state_wall[alive], state_boot[alive]
    if state_wall.size < 2:
        raise IdentificationError(f"{data.source}: too few state samples")
    t0_wall = float(state_wall[0])
    att_ok = data.att_wall_s >= t0_wall
    pos_ok = data.pos_wall_s >= t0_wall
    t_att, w_att = data.att_boot_s[att_ok], data.omega_frd_rad_s[att_ok]
    r33, tilt = data.r33[att_ok], data.tilt_rad[att_ok]
    t_pos, p_pos, v_pos = data.pos_boot_s[pos_ok], data.p_ned_m[pos_ok], data.v_ned_m_s[pos_ok]

    def ap(wall: np.ndarray) -> np.ndarray:
        return autopilot_time(wall, state_wall, state_boot)

    cmd_ok = data.cmd_wall_s >= t0_wall
    t_cmd = ap(data.cmd_wall_s[cmd_ok])
    cmd_w = data.cmd_omega_frd_rad_s[cmd_ok]
    cmd_u = data.cmd_thrust_norm[cmd_ok]
    fin = np.isfinite(t_cmd)
    t_cmd, cmd_w, cmd_u = t_cmd[fin], cmd_w[fin], cmd_u[fin]
    if t_cmd.size < 2:
        raise IdentificationError(f"{data.source}: no SET_ATTITUDE_TARGET sent while the "
                                  "autopilot's telemetry was received")
    order = np.argsort(t_cmd, kind="stable")
    t_cmd, cmd_w, cmd_u = t_cmd[order], cmd_w[order], cmd_u[order]
    answer_s = _answer_wall_s(data.cmd_wall_s[cmd_ok][fin][order], state_wall, state_boot)

    hb_t = ap(data.hb_wall_s)
    ext_t = ap(data.landed_wall_s)
    ground_z = _ground_z(data, hb_t, t_pos, p_pos)
    windows = _in_effect(t_cmd, hb_t, data.hb_armed & (data.hb_main_mode == PX4_MAIN_MODE_OFFBOARD),
                         ext_t, data.landed_state == MAV_LANDED_STATE_IN_AIR, opt)

    # thrust at a bound (PX4 clamps to [0, 1]): neither thrust nor rates follow the model there
    sat_t = t_cmd[np.isfinite(cmd_u) & ((cmd_u <= opt.thrust_bound) | (cmd_u >= 1 - opt.thrust_bound))]

    def usable(t: np.ndarray) -> np.ndarray:
        m = _inside(t, windows, opt.warmup_s)
        if ground_z is not None and t_pos.size:
            z = np.interp(t, t_pos, p_pos[:, 2])
            m &= z < ground_z - opt.min_height_m
        if t_att.size:  # small angles only: beyond them the axes couple and lift is lost
            m &= np.interp(t, t_att, tilt) <= math.radians(opt.max_tilt_deg)
        if sat_t.size:
            i = np.clip(np.searchsorted(sat_t, t), 1, sat_t.size) - 1
            m &= ~((t >= sat_t[i]) & (t - sat_t[i] <= opt.saturation_hold_s))
        return m

    if t_att.size == 0:
        raise IdentificationError(f"{data.source}: no attitude samples after the start")
    grid = Grid.covering(min(float(t_cmd[0]), float(t_att[0])) - opt.max_delay_s - 0.01,
                         max(float(t_cmd[-1]), float(t_att[-1])) + 0.01)
    errors: dict[str, str] = {}
    axes: dict[str, DelayLagFit] = {}
    m_att = usable(t_att)
    for i, axis in enumerate(AXES):
        ok = np.isfinite(cmd_w[:, i])
        try:
            u = hold_on_grid(grid, t_cmd[ok], cmd_w[ok, i])
            axes[axis] = fit_delay_lag(axis, grid, u, t_att[m_att], w_att[m_att, i],
                                       max_delay_s=opt.max_delay_s, max_tau_s=opt.max_tau_s,
                                       min_input_std=opt.min_rate_std_rad_s)
        except IdentificationError as exc:
            errors[axis] = str(exc)
    thrust_fit = None
    try:
        thrust_fit = _fit_thrust(grid, t_cmd, cmd_u, t_pos, v_pos, t_att, r33, usable, opt)
    except IdentificationError as exc:
        errors["thrust"] = str(exc)
    if not axes and thrust_fit is None:
        raise IdentificationError(f"{data.source}: nothing identified: " + "; ".join(errors.values()))
    rate = (state_boot[-1] - state_boot[0]) / max(state_wall[-1] - state_wall[0], 1e-9)
    return _result(data, opt, axes, thrust_fit, errors, windows, answer_s, rate, m_att, tilt)


def _fit_thrust(grid: Grid, t_cmd: np.ndarray, cmd_u: np.ndarray, t_pos: np.ndarray,
                v_pos: np.ndarray, t_att: np.ndarray, r33: np.ndarray, usable: Any,
                opt: AnalysisOptions) -> DelayLagFit:
    ok = np.isfinite(cmd_u)
    if t_pos.size < 10:
        raise IdentificationError("thrust: no LOCAL_POSITION_NED velocity to fit against")
    width = max(int(round(opt.accel_smooth_s / grid.dt_s)), 1)
    u = hold_on_grid(grid, t_cmd[ok], cmd_u[ok])
    a_up = smoothed_derivative(grid, t_pos, -v_pos[:, 2], width)
    # one acceleration sample per velocity sample, away from the grid's edges
    m = usable(t_pos)
    idx = np.clip(np.round(grid.index(t_pos)).astype(np.int64), 0, grid.n - 1)
    mult = np.interp(t_pos, t_att, r33) if t_att.size else np.ones_like(t_pos)
    return fit_delay_lag("thrust", grid, u, t_pos[m], a_up[idx][m], multiplier=mult[m],
                         post=lambda x: smooth(x, width), max_delay_s=opt.max_delay_s,
                         max_tau_s=opt.max_tau_s, min_input_std=opt.min_thrust_std)


def _result(data: FlightData, opt: AnalysisOptions, axes: dict[str, DelayLagFit],
            thrust: DelayLagFit | None, errors: dict[str, str], windows: list[tuple[float, float]],
            answer_s: np.ndarray, clock_rate: float, m_att: np.ndarray,
            tilt: np.ndarray) -> dict[str, Any]:
    for name, f in axes.items():
        why = _untrustworthy(f)
        if why:
            errors[name] = f"{name}: fit not trustworthy ({why})"
    rp = [axes[a] for a in ("roll", "pitch") if a in axes and a not in errors]
    if len(rp) == 2 and (why := _disagree(rp[0], rp[1])):
        errors["rate"] = f"roll and pitch disagree ({why}): the loop was not steady in this flight"
        rp = []
    out: dict[str, Any] = {
        "source": data.source,
        "rate_delay_s": _weighted([f.delay_s for f in rp], rp),
        "rate_tau_s": _weighted([f.tau_s for f in rp], rp),
        "rate_axes_used": [f.name for f in rp],
    }
    hover = accel = scale = None
    if thrust is not None and thrust.gain > 0 and -thrust.offset > 0 and \
            0.3 < thrust.gain * (-thrust.offset / thrust.gain) / opt.gravity_m_s2 < 3.0:
        hover = -thrust.offset / thrust.gain
        accel = opt.gravity_m_s2 / hover
        scale = opt.nominal_mass_kg * accel if opt.nominal_mass_kg > 0 else None
    elif thrust is not None:
        errors["thrust"] = (f"thrust: fit without a physical hover point (slope {thrust.gain:.3g} "
                            f"m/s^2 per unit thrust, offset {thrust.offset:.3g} m/s^2)")
    out.update({
        "hover_thrust_norm": hover,
        "accel_per_norm_m_s2": accel,
        "accel_slope_m_s2": thrust.gain if thrust is not None else None,
        "thrust_scale_n": scale,
        "nominal_mass_kg": opt.nominal_mass_kg or None,
        "thrust_delay_s": thrust.delay_s if thrust is not None else None,
        "thrust_tau_s": thrust.tau_s if thrust is not None else None,
        "thrust_lag_identified": thrust is not None and _lag_consistent(thrust),
        "axes": {name: f.as_dict() for name, f in axes.items()},
        "thrust": thrust.as_dict() if thrust is not None else None,
        "errors": errors,
        "windows": [[round(a, 3), round(b, 3)] for a, b in windows],
        "in_effect_s": float(sum(b - a for a, b in windows)),
        "max_tilt_deg": float(np.degrees(np.max(tilt[m_att]))) if m_att.any() else None,
        "clock": {
            "rate_source": data.rate_source,
            # autopilot seconds per wall second over the flight (lockstep --speed)
            "autopilot_per_wall": round(float(clock_rate), 4),
            # wall time from the arrival of the newest sample to the command's send, ms
            "answer_wall_ms_median": _ms(np.nanmedian(answer_s)) if answer_s.size else None,
            "answer_wall_ms_p95": _ms(np.nanpercentile(answer_s, 95)) if answer_s.size else None,
        },
        "frames_undecodable": data.frames_undecodable,
    })
    return out


def _weighted(values: list[float], fits: list[DelayLagFit]) -> float | None:
    """Mean of ``values`` weighted by 1 / NRMSE^2 of their fits (a noisier fit counts less)."""
    if not fits:
        return None
    w = np.array([1.0 / max(f.nrmse, 1e-3) ** 2 for f in fits])
    return float(np.dot(w, values) / w.sum())


def _untrustworthy(f: DelayLagFit) -> str:
    """Why a body-rate fit is no estimate ("" when it is one): a rate loop answers its command
    with a gain near 1, and the fit has to explain the response and lie inside the search."""
    if f.at_bound:
        return f"delay {f.delay_s * 1e3:.0f} ms / lag {f.tau_s * 1e3:.0f} ms on a search bound"
    if not MIN_RATE_GAIN <= f.gain <= MAX_RATE_GAIN:
        return f"gain {f.gain:.2f} outside [{MIN_RATE_GAIN:g}, {MAX_RATE_GAIN:g}]"
    if f.r2 < MIN_RATE_R2:
        return f"R^2 {f.r2:.2f} < {MIN_RATE_R2:g}"
    if f.segments_excited and not f.segments_used:
        return "no excited stretch fitted consistently"
    return ""


def _disagree(a: DelayLagFit, b: DelayLagFit) -> str:
    """Why roll and pitch (the same rate loop, the same motors) are too far apart to average."""
    scale = 0.5 * (a.delay_s + a.tau_s + b.delay_s + b.tau_s)
    if abs(a.delay_s - b.delay_s) > 0.3 * scale + 0.005:
        return f"delays {a.delay_s * 1e3:.0f} / {b.delay_s * 1e3:.0f} ms"
    if abs(a.tau_s - b.tau_s) > 0.5 * scale + 0.005:
        return f"lags {a.tau_s * 1e3:.0f} / {b.tau_s * 1e3:.0f} ms"
    return ""


def _lag_consistent(f: DelayLagFit) -> bool:
    """The thrust channel's delay and lag count as identified (for the profile) when the fit
    explains most of the acceleration (R^2 >= THRUST_MIN_R2) and its stretches agree (spreads
    within half of D + tau, plus 10 ms); the hover thrust does not need this."""
    tol = 0.5 * (f.delay_s + f.tau_s) + 0.01
    spreads = [x for x in (f.delay_spread_s, f.tau_spread_s) if math.isfinite(x)]
    return (f.r2 >= THRUST_MIN_R2 and not f.at_bound and f.segments_used >= 2
            and all(x <= tol for x in spreads))


def _ms(x: float) -> float | None:
    return round(float(x) * 1000.0, 3) if math.isfinite(float(x)) else None


def _answer_wall_s(wall_q: np.ndarray, wall_s: np.ndarray, boot_s: np.ndarray) -> np.ndarray:
    """Wall time from the arrival of the newest sample (the one that first reached the running
    maximum of time_boot) to each query, s; NaN before any sample."""
    newest = np.maximum.accumulate(boot_s)
    first = np.where(np.concatenate([[True], newest[1:] > newest[:-1]]), np.arange(boot_s.size), 0)
    np.maximum.accumulate(first, out=first)
    i = np.searchsorted(wall_s, wall_q, side="right") - 1
    return np.where(i >= 0, wall_q - wall_s[first[np.clip(i, 0, None)]], np.nan)


def _ground_z(data: FlightData, hb_t: np.ndarray, t_pos: np.ndarray,
              p_pos: np.ndarray) -> float | None:
    """NED z of the ground: median z before the first armed heartbeat (else the flight's max)."""
    if t_pos.size == 0:
        return None
    armed_t = hb_t[data.hb_armed & np.isfinite(hb_t)]
    before = p_pos[t_pos < armed_t[0], 2] if armed_t.size else np.zeros(0)
    return float(np.median(before)) if before.size >= 5 else float(np.max(p_pos[:, 2]))


def _in_effect(t_cmd: np.ndarray, hb_t: np.ndarray, hb_ok: np.ndarray, ext_t: np.ndarray,
               ext_air: np.ndarray, opt: AnalysisOptions) -> list[tuple[float, float]]:
    """Autopilot-time intervals in which our setpoints were in effect in the air."""
    spans = _both_ends(hb_t, hb_ok)
    if ext_t.size:
        spans = _intersect(spans, _both_ends(ext_t, ext_air))
    gaps = np.diff(t_cmd)
    cmd_spans: list[tuple[float, float]] = []
    start = float(t_cmd[0])
    for k in np.flatnonzero(gaps > opt.max_hold_s):
        cmd_spans.append((start, float(t_cmd[k])))
        start = float(t_cmd[k + 1])
    cmd_spans.append((start, float(t_cmd[-1])))
    return [(a, b) for a, b in _intersect(spans, cmd_spans) if b > a]


def _both_ends(t: np.ndarray, ok: np.ndarray) -> list[tuple[float, float]]:
    """Intervals between consecutive reports (finite times) that are both ``ok``, merged."""
    fin = np.isfinite(t)
    t, ok = t[fin], ok[fin]
    spans: list[tuple[float, float]] = []
    for k in range(t.size - 1):
        if ok[k] and ok[k + 1]:
            if spans and spans[-1][1] == float(t[k]):
                spans[-1] = (spans[-1][0], float(t[k + 1]))
            else:
                spans.append((float(t[k]), float(t[k + 1])))
    return spans


def _intersect(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out = []
    for a0, a1 in a:
        for b0, b1 in b:
            lo, hi = max(a0, b0), min(a1, b1)
            if hi > lo:
                out.append((lo, hi))
    return sorted(out)


def _inside(t: np.ndarray, windows: list[tuple[float, float]], warmup_s: float) -> np.ndarray:
    m = np.zeros(t.shape, dtype=bool)
    for a, b in windows:
        m |= (t >= a + warmup_s) & (t <= b)
    return m
