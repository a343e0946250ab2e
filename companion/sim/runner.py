"""Controller and plant in one process, in lockstep: the in-process simulation.

At each control instant t_k the controller sees the plant's true state and the newest reference
report, and its command is applied to the plant over [t_k, t_k + dt).  The same pure
``companion.core`` step runs here, in replay and in flight.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from companion.config import Config
from companion.core import predictor as pr
from companion.core.conditioning import add_report, initial_conditioner, reference_at
from companion.core.controller import Measurement, init_state, step
from companion.core.fuzzy import theta_norm
from companion.params import conditioner_params, controller_params, predictor_params
from companion.sim.reference import ReportSettings, ReportStream, paper_reference
from sitl_mock import dynamics

DIVERGED_EP_M = 1e3  # |e_p| beyond this (or non-finite) ends the run as diverged


@dataclass(frozen=True, slots=True)
class SimResult:
    """Time series of one run (arrays of shape (n,) or (n, 3)) and its transmissions."""

    t_s: np.ndarray
    p_ned_m: np.ndarray
    p_d_ned_m: np.ndarray  # true reference (40)
    p_ref_ned_m: np.ndarray  # the reference sample the controller saw
    p_ref_dot_hat_m_s: np.ndarray
    e_p_m: np.ndarray  # p - p_d, against the true reference
    thrust_n: np.ndarray  # applied (held) thrust
    thrust_cmd_n: np.ndarray  # T of each step
    omega_frd_rad_s: np.ndarray  # applied (held) body rates
    omega_hat_rad_s: np.ndarray
    theta_norm: np.ndarray
    d_hat_n: np.ndarray
    d_true_n: np.ndarray  # compound disturbance the observer must supply (see run())
    r3_dot_r3d: np.ndarray
    trigger_value: np.ndarray
    tx_t_s: np.ndarray  # transmission instants
    tx_cause: tuple[str, ...]
    diverged: bool
    wall_s: float
    dt_s: float


def run(
    cfg: Config,
    reports: ReportSettings = ReportSettings(),
    seed: int = 0,
    duration_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    step_ns: list[int] | None = None,
    uplink_delay_s: float = 0.0,
    state_rate_hz: float = 0.0,
    uplink_jitter_s: float = 0.0,
    downlink_delay_s: float = 0.0,
    downlink_jitter_s: float = 0.0,
) -> SimResult:
    """Simulate ``cfg`` in lockstep; one ``seed`` gives one run, bit for bit.

    The "true" compound disturbance plotted beside D_hat is what (24) leaves to the observer
    given the current fuzzy estimate: D = m_o v_dot - f - m_o g e3 - Theta_hat^T varpi
    = m_o d + (m_o / m - 1) f - Theta_hat^T varpi, computed from the plant's truth.

    ``step_ns``, when given, receives the duration of every controller step (benchmarks only).
    ``uplink_delay_s`` delays every command on its way to the vehicle (link and autopilot
    latency), rounded to whole control steps.  ``state_rate_hz`` > 0 samples the vehicle's state
    at that rate (as a narrow downlink delivers it) while the controller still runs every step:
    without a predictor the controller holds the newest sample; with one, the predictor bridges
    from the newest sample to now (and on over its horizon) with the commands already sent.
    ``uplink_jitter_s`` > 0: each *transmitted* command waits ``uplink_delay_s`` plus a uniform
    draw in [0, jitter] (seeded by ``seed``), delivered in order, as a serial radio's TDM wait
    (configs/links/sik57600.toml); the vehicle flies the newest delivered command.
    ``downlink_delay_s`` / ``downlink_jitter_s`` (with ``state_rate_hz`` and a predictor): each
    state sample reaches the controller that much (+ U(0, jitter), in order) after it was
    taken, stamped with its own time, as over a radio once the clock offset is known; the
    bridge predicts from it over its age.
    """
    sim = cfg.simulation
    dt = sim.dt_s
    duration = sim.duration_s if duration_s is None else duration_s
    n = int(round(duration / dt)) + 1
    seeds = np.random.SeedSequence(seed).spawn(2)
    rng_plant = np.random.default_rng(seeds[0])
    stream = ReportStream(cfg.reference, reports, np.random.default_rng(seeds[1]))
    pc = cfg.plant
    plant_p = dynamics.PlantParams(
        mass_kg=pc.mass_kg, gravity_m_s2=pc.gravity_m_s2, disturbance=pc.disturbance,
        disturbance_tau_s=pc.disturbance_tau_s, disturbance_gain_m_s2=pc.disturbance_gain_m_s2,
        noise_sample_s=pc.noise_sample_s,
    )
    cp = controller_params(cfg)
    kp = conditioner_params(cfg)
    pp = predictor_params(cfg)
    pst = pr.initial_state()
    force_hat: tuple[float, float, float] = (0.0, 0.0, 0.0)
    prev_out = None  # the previous step's output (the observer's p_d_dot for the extrapolation)
    use_kf_velocity = kp is not None and cfg.conditioning.velocity_source == "conditioner"
    cond = initial_conditioner()
    held_ref: tuple[float, float, float] | None = None
    x = x0 = dynamics.initial_state(sim.p0_ned_m, sim.v0_ned_m_s)
    m_o, m_true = cp.m_o_kg, pc.mass_kg
    rate_tau = pc.rate_tau_s
    thrust_tau = pc.thrust_tau_s
    drag = pc.drag_n_per_m_s
    thr_act = 0.0
    delay_steps = int(round(uplink_delay_s / dt))
    if delay_steps < 0:
        raise ValueError(f"uplink delay must be >= 0, got {uplink_delay_s}")
    pending: list[tuple[float, tuple[float, float, float]]] = []
    rng_link = np.random.default_rng(np.random.SeedSequence([seed, 13]))
    in_flight: list[tuple[float, float, tuple[float, float, float]]] = []  # (arrival, T, Omega)
    rng_down = np.random.default_rng(np.random.SeedSequence([seed, 17]))
    samples_due: list[tuple[float, pr.Sample]] = []  # state samples on the downlink
    delivered: tuple[float, tuple[float, float, float]] | None = None
    state_every = 1 if state_rate_hz <= 0.0 else max(1, int(round(1.0 / (state_rate_hz * dt))))
    sample = pr.Sample(x0.p_ned_m, x0.v_ned_m_s, x0.r_body_to_ned, 0.0)  # the newest one
    bridge = pr.BridgeState()
    blend_tau_s = 1.0 / state_rate_hz if state_rate_hz > 0.0 else 0.0
    om: tuple[float, ...] = (0.0, 0.0, 0.0)

    cols = {k: np.full((n, 3), np.nan) for k in (
        "p", "pd", "pref", "vdh", "ep", "om", "omh", "dh", "dt")}
    sc = {k: np.full(n, np.nan) for k in ("thr", "thc", "thn", "cos", "trg")}
    tx_t: list[float] = []
    tx_c: list[str] = []
    state = None
    diverged = False
    wall0 = time.perf_counter()
    last = 0
    for k in range(n):
        t = k * dt
        v_ref = None
        if kp is None:  # the paper's way: the newest raw sample, held
            for _, pos in stream.arrivals(t, dt):
                held_ref = pos
            p_ref = held_ref
        else:
            for ts, pos in stream.arrivals(t, dt):
                cond = add_report(kp, cond, ts, pos)
            cond, p_ref, v_cond = reference_at(kp, cond, t)
            if use_kf_velocity:
                v_ref = v_cond
        if k % state_every == 0:
            taken = pr.Sample(x.p_ned_m, x.v_ned_m_s, x.r_body_to_ned, t)
            if downlink_delay_s > 0.0 or downlink_jitter_s > 0.0:
                due = t + downlink_delay_s + float(rng_down.uniform(0.0, downlink_jitter_s))
                samples_due.append((max(due, samples_due[-1][0]) if samples_due else due, taken))
            else:
                sample = taken
        while samples_due and samples_due[0][0] <= t + 1e-12:
            sample = samples_due.pop(0)[1]
        meas = Measurement(sample.p_ned_m, sample.v_ned_m_s, sample.r_body_to_ned, p_ref, v_ref,
                           a_ref_ned_m_s2=cond.a_s if kp is not None else (0.0, 0.0, 0.0))
        if pp is not None:
            v_ext = v_ref if v_ref is not None else (
                prev_out.p_ref_dot_hat_m_s if prev_out is not None else (0.0, 0.0, 0.0))
            if state_every > 1:  # slow state: bridge from the newest sample
                meas, bridge, pst = pr.bridged_measurement(pp, bridge, pst, sample, meas, v_ext, t,
                                                           force_hat, blend_tau_s)
            else:
                pst = pr.advance(pp, pst, t)
                meas = pr.predicted_measurement(pp, pst, meas, v_ext, meas.a_ref_ned_m_s2,
                                                force_hat)
        if state is None:
            state = init_state(cp, meas, t)
            state, out = step(cp, state, meas, 0.0)
        elif step_ns is None:
            state, out = step(cp, state, meas, dt)
        else:
            t0 = time.perf_counter_ns()
            state, out = step(cp, state, meas, dt)
            step_ns.append(time.perf_counter_ns() - t0)
        prev_out = out
        if pp is not None:
            force_hat = tuple(out.d_hat_n[i] + out.varpi_theta_n[i] for i in range(3))  # type: ignore[assignment]
            if out.transmit:
                pst = pr.record_command(pst, pr.Command(t, out.omega_frd_rad_s, out.thrust_n))
        pd = paper_reference(cfg.reference, t)
        p = x.p_ned_m
        ep = (p[0] - pd[0], p[1] - pd[1], p[2] - pd[2])
        r = x.r_body_to_ned
        r3 = (r[2], r[5], r[8])
        f = tuple(-out.thrust_n * c for c in r3)
        d = x.d_ned_m_s2
        cols["p"][k] = p
        cols["pd"][k] = pd
        cols["pref"][k] = p_ref
        cols["vdh"][k] = out.p_ref_dot_hat_m_s
        cols["ep"][k] = ep
        cols["om"][k] = out.omega_frd_rad_s
        cols["omh"][k] = out.omega_hat_rad_s
        cols["dh"][k] = out.d_hat_n
        cols["dt"][k] = [m_o * d[i] + (m_o / m_true - 1.0) * f[i] - out.varpi_theta_n[i]
                         for i in range(3)]
        sc["thr"][k] = out.thrust_n
        sc["thc"][k] = out.thrust_cmd_n
        sc["thn"][k] = theta_norm(state.theta)
        sc["cos"][k] = r3[0] * out.r3d[0] + r3[1] * out.r3d[1] + r3[2] * out.r3d[2]
        sc["trg"][k] = out.trigger_value
        if out.transmit:
            tx_t.append(t)
            tx_c.append(out.cause)
        last = k
        e_norm = math.sqrt(ep[0] ** 2 + ep[1] ** 2 + ep[2] ** 2)
        if not math.isfinite(e_norm) or e_norm > DIVERGED_EP_M or not math.isfinite(out.thrust_n):
            diverged = True
            break
        if k + 1 < n:
            thrust_cmd, omega_cmd = out.thrust_n, out.omega_frd_rad_s
            if uplink_jitter_s > 0.0:
                if out.transmit:
                    arrive = t + uplink_delay_s + float(rng_link.uniform(0.0, uplink_jitter_s))
                    if in_flight:
                        arrive = max(arrive, in_flight[-1][0])  # in order, as a serial link
                    in_flight.append((arrive, thrust_cmd, omega_cmd))
                while in_flight and in_flight[0][0] <= t + 1e-12:
                    _, th, omg = in_flight.pop(0)
                    delivered = (th, omg)
                if delivered is not None:  # before the first lands: the initial one, at once
                    thrust_cmd, omega_cmd = delivered
            elif delay_steps:  # the vehicle gets the command of delay_steps ago (the first, held,
                pending.append((thrust_cmd, omega_cmd))  # until that much time has passed)
                thrust_cmd, omega_cmd = pending[0]
                if len(pending) > delay_steps:
                    pending.pop(0)
            if thrust_tau > 0.0:  # the motors: first-order lag of the thrust
                thr_act += (1.0 - math.exp(-dt / thrust_tau)) * (thrust_cmd - thr_act)
                thrust_cmd = thr_act
            if rate_tau > 0.0:  # the vehicle's rate loop: first-order lag towards the command
                c = 1.0 - math.exp(-dt / rate_tau)
                om = tuple(om[i] + c * (omega_cmd[i] - om[i]) for i in range(3))
            else:
                om = omega_cmd
            x = dynamics.step(plant_p, x, thrust_cmd, om, dt, rng_plant)
            if drag > 0.0:  # linear drag (PX4 SIH's SIH_KDV), applied over the step
                c_d = math.exp(-drag / pc.mass_kg * dt)
                x = x._replace(v_ned_m_s=tuple(c * c_d for c in x.v_ned_m_s))
        if progress is not None and k % 1000 == 0:
            progress(t)
    wall = time.perf_counter() - wall0
    keep = slice(0, last + 1)
    return SimResult(
        t_s=np.arange(last + 1) * dt, p_ned_m=cols["p"][keep], p_d_ned_m=cols["pd"][keep],
        p_ref_ned_m=cols["pref"][keep], p_ref_dot_hat_m_s=cols["vdh"][keep],
        e_p_m=cols["ep"][keep], thrust_n=sc["thr"][keep], thrust_cmd_n=sc["thc"][keep],
        omega_frd_rad_s=cols["om"][keep], omega_hat_rad_s=cols["omh"][keep],
        theta_norm=sc["thn"][keep], d_hat_n=cols["dh"][keep], d_true_n=cols["dt"][keep],
        r3_dot_r3d=sc["cos"][keep], trigger_value=sc["trg"][keep],
        tx_t_s=np.array(tx_t), tx_cause=tuple(tx_c), diverged=diverged, wall_s=wall, dt_s=dt,
    )
