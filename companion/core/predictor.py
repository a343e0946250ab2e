"""State predictor over the vehicle's loop delay (a Smith-predictor style compensator; ours).

Why: the paper's controller assumes the body rates it computes act at once on the state it
measured.  A real autopilot answers a setpoint after a loop delay D (PX4 + SIH: about 48 ms,
link, estimator and motors together) and a lag tau; the disturbance observer (27) then sees its
own late commands as disturbance and the loop diverges at D ~ 50 ms (../shared/DELAY-NOTES.md,
and measured here: 2.05 m RMSE at 50 ms in process).  The command computed now acts from t + D,
so the controller should be computing it for the state at t + D.  That state follows from the
measured one at t through the nominal model, driven by the commands *already sent* (they are
what the vehicle flies between t and t + D):

    omega_act' = (u_omega(s - D) - omega_act) / tau          (vehicle rate loop, first order)
    T_act'     = (u_T(s - D) - T_act) / tau_T                (thrust response)
    R' = R S(omega_act),   v' = g e3 - T_act R e3 / m_o + F_hat / m_o,   p' = v

with ``F_hat`` the controller's current estimate of the force the model lacks (D_hat of (28)
plus Theta_hat^T varpi of (10)), held over the horizon.  The actual rates and thrust are the
model's own (a Smith predictor: noise-free, driven by the commands), kept in
:class:`PredictorState` and advanced to each measurement time by :func:`advance`.

Pure: no clock, time is passed in (autopilot seconds); the state is a value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from companion.core.controller import Measurement

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class PredictorParams:
    """Nominal model of the vehicle's answer to a setpoint."""

    delay_s: float  # D: loop delay from a command to the start of its effect, s
    rate_tau_s: float  # first-order lag of the body rates, s (0: immediate)
    thrust_tau_s: float  # first-order lag of the thrust, s (0: immediate)
    m_o_kg: float  # nominal mass m_o, kg
    g_m_s2: float  # g, m/s^2
    horizon_s: float  # prediction horizon (normally D), s
    substep_s: float = 0.005  # integration step of the prediction, s

    def __post_init__(self) -> None:
        for name in ("delay_s", "rate_tau_s", "thrust_tau_s", "horizon_s"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"predictor {name} must be >= 0")
        if not self.substep_s > 0.0 or not self.m_o_kg > 0.0:
            raise ValueError("predictor substep_s and m_o_kg must be > 0")


class Command(NamedTuple):
    """A setpoint as sent: autopilot time of the step that decided it, rates, thrust (N)."""

    t_s: float
    omega_frd_rad_s: Vec3
    thrust_n: float


class PredictorState(NamedTuple):
    """The vehicle model's rate/thrust at ``t_s`` and the commands that can still act."""

    t_s: float | None
    omega_act_rad_s: Vec3
    thrust_act_n: float
    history: tuple[Command, ...]  # oldest first; the first one is in effect at t_s - D


def initial_state() -> PredictorState:
    """No command sent yet: the vehicle at rest, zero rates and no thrust (on the ground)."""
    return PredictorState(None, ZERO3, 0.0, ())


def record_command(s: PredictorState, cmd: Command) -> PredictorState:
    """Append a command that was just transmitted (times must not go backwards)."""
    if s.history and cmd.t_s < s.history[-1].t_s:
        return s._replace(history=s.history[:-1] + (cmd,))  # same step re-decided: keep newest
    return s._replace(history=s.history + (cmd,))


def _command_at(history: tuple[Command, ...], t_s: float) -> tuple[Vec3, float]:
    """The command in effect at the vehicle at ``t_s`` (decided at or before t_s - D)."""
    cur: tuple[Vec3, float] = (ZERO3, 0.0)
    for c in history:
        if c.t_s <= t_s + 1e-12:
            cur = (c.omega_frd_rad_s, c.thrust_n)
        else:
            break
    return cur


def _switch_times(history: tuple[Command, ...], delay_s: float, t0: float, t1: float) -> list[float]:
    """Instants in (t0, t1) at which the command in effect at the vehicle changes."""
    return [c.t_s + delay_s for c in history if t0 < c.t_s + delay_s < t1]


def _lag(x: float, u: float, tau: float, h: float) -> float:
    return u if tau <= 0.0 else u + (x - u) * math.exp(-h / tau)


def _segments(p: PredictorParams, s: PredictorState, t0: float, t1: float,
              max_h: float) -> list[tuple[float, float]]:
    """(start, length) pieces of [t0, t1] on which the delayed command is constant."""
    cuts = [t0, *_switch_times(s.history, p.delay_s, t0, t1), t1]
    out = []
    for a, b in zip(cuts, cuts[1:]):
        n = max(1, int(math.ceil((b - a) / max_h - 1e-9)))
        h = (b - a) / n
        out.extend((a + i * h, h) for i in range(n))
    return out


def advance(p: PredictorParams, s: PredictorState, t_s: float) -> PredictorState:
    """Move the modelled rates and thrust to ``t_s`` and drop commands that can no longer act."""
    if s.t_s is None:  # the model starts at rest, at the first command (or now)
        start = min(s.history[0].t_s, t_s) if s.history else t_s
        s = s._replace(t_s=start)
    if t_s <= s.t_s:
        return s
    om, thr = s.omega_act_rad_s, s.thrust_act_n
    for a, h in _segments(p, s, s.t_s, t_s, math.inf):
        u_om, u_t = _command_at(s.history, a + 0.5 * h - p.delay_s)
        om = (_lag(om[0], u_om[0], p.rate_tau_s, h), _lag(om[1], u_om[1], p.rate_tau_s, h),
              _lag(om[2], u_om[2], p.rate_tau_s, h))
        thr = _lag(thr, u_t, p.thrust_tau_s, h)
    return _prune(p, PredictorState(t_s, om, thr, s.history))


def _prune(p: PredictorParams, s: PredictorState) -> PredictorState:
    assert s.t_s is not None
    # keep the command in effect at t - D and everything after it
    cutoff = s.t_s - p.delay_s
    hist = s.history
    i = 0
    while i + 1 < len(hist) and hist[i + 1].t_s <= cutoff:
        i += 1
    return s._replace(history=hist[i:]) if i else s


def _rotate(r: Mat3, w: Vec3, h: float) -> Mat3:
    """R exp(S(w) h) by Rodrigues' formula (body-frame rates), written out: this runs twice per
    sub-step of every prediction, on the control step's path."""
    wx, wy, wz = w[0] * h, w[1] * h, w[2] * h
    th2 = wx * wx + wy * wy + wz * wz
    if th2 < 1e-24:
        return r
    th = math.sqrt(th2)
    a = math.sin(th) / th
    b = (1.0 - math.cos(th)) / th2
    # E = I + a K + b K^2, K = S(w h); K^2 = w w^T - th^2 I
    e00 = 1.0 + b * (wx * wx - th2)
    e11 = 1.0 + b * (wy * wy - th2)
    e22 = 1.0 + b * (wz * wz - th2)
    bxy, bxz, byz = b * wx * wy, b * wx * wz, b * wy * wz
    e01, e10 = bxy - a * wz, bxy + a * wz
    e02, e20 = bxz + a * wy, bxz - a * wy
    e12, e21 = byz - a * wx, byz + a * wx
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = r
    return (r0 * e00 + r1 * e10 + r2 * e20, r0 * e01 + r1 * e11 + r2 * e21,
            r0 * e02 + r1 * e12 + r2 * e22,
            r3 * e00 + r4 * e10 + r5 * e20, r3 * e01 + r4 * e11 + r5 * e21,
            r3 * e02 + r4 * e12 + r5 * e22,
            r6 * e00 + r7 * e10 + r8 * e20, r6 * e01 + r7 * e11 + r8 * e21,
            r6 * e02 + r7 * e12 + r8 * e22)


def _integrate(p: PredictorParams, s: PredictorState, t0: float, t1: float, pos: Vec3,
               vel: Vec3, r: Mat3, om: Vec3, thr: float,
               force_hat_n: Vec3) -> tuple[Vec3, Vec3, Mat3, Vec3, float]:
    """The nominal model from (pos, vel, r, om, thr) at t0 to t1, driven by the commands in
    ``s.history`` (delayed by D); returns the same five at t1."""
    inv_m = 1.0 / p.m_o_kg
    g = p.g_m_s2
    px, py, pz = pos
    vx, vy, vz = vel
    for a, h in _segments(p, s, t0, t1, p.substep_s):
        u_om, u_t = _command_at(s.history, a + 0.5 * h - p.delay_s)
        om1 = (_lag(om[0], u_om[0], p.rate_tau_s, h), _lag(om[1], u_om[1], p.rate_tau_s, h),
               _lag(om[2], u_om[2], p.rate_tau_s, h))
        thr1 = _lag(thr, u_t, p.thrust_tau_s, h)
        w_mid = (0.5 * (om[0] + om1[0]), 0.5 * (om[1] + om1[1]), 0.5 * (om[2] + om1[2]))
        t_mid = 0.5 * (thr + thr1)
        r_half = _rotate(r, w_mid, 0.5 * h)  # thrust axis at the middle of the piece
        ax = (-t_mid * r_half[2] + force_hat_n[0]) * inv_m
        ay = (-t_mid * r_half[5] + force_hat_n[1]) * inv_m
        az = (-t_mid * r_half[8] + force_hat_n[2]) * inv_m + g
        px += (vx + 0.5 * ax * h) * h
        py += (vy + 0.5 * ay * h) * h
        pz += (vz + 0.5 * az * h) * h
        vx, vy, vz = vx + ax * h, vy + ay * h, vz + az * h
        r = _rotate(r, w_mid, h)
        om, thr = om1, thr1
    return (px, py, pz), (vx, vy, vz), r, om, thr


def predict(p: PredictorParams, s: PredictorState, p_ned_m: Vec3, v_ned_m_s: Vec3,
            r_body_to_ned: Mat3, force_hat_n: Vec3,
            horizon_s: float | None = None) -> tuple[Vec3, Vec3, Mat3]:
    """The state at ``s.t_s + horizon_s`` (default ``p.horizon_s``) from the one measured at
    ``s.t_s``.

    ``s`` must have been advanced to the measurement time; ``force_hat_n`` is the modelled
    force the nominal model lacks (D_hat + Theta_hat^T varpi, N), held.  Returns
    (p_ned_m, v_ned_m_s, R body->NED, row-major).
    """
    h = p.horizon_s if horizon_s is None else horizon_s
    if s.t_s is None or h <= 0.0:
        return p_ned_m, v_ned_m_s, r_body_to_ned
    pos, vel, r, _, _ = _integrate(p, s, s.t_s, s.t_s + h, p_ned_m, v_ned_m_s, r_body_to_ned,
                                   s.omega_act_rad_s, s.thrust_act_n, force_hat_n)
    return pos, vel, r


def force_at_vehicle(s: PredictorState, r_body_to_ned: Mat3) -> Vec3:
    """f = -T_act R e3: the thrust force the model says acts at ``s.t_s`` (for the DO (27))."""
    t = s.thrust_act_n
    return (-t * r_body_to_ned[2], -t * r_body_to_ned[5], -t * r_body_to_ned[8])


def extrapolate_reference(p_ref_ned_m: Vec3, v_ref_ned_m_s: Vec3, a_ref_ned_m_s2: Vec3,
                          horizon_s: float) -> tuple[Vec3, Vec3]:
    """p_d and p_d_dot at ``t + horizon_s`` from their values (and p_d_ddot) at t.

    The controller acts on the state at t + D, so it must track the reference of t + D: leaving
    it at p_d(t) costs ~6 cm at 100 ms (../shared/DELAY-NOTES.md, point 2).
    """
    h = horizon_s
    p = tuple(p_ref_ned_m[i] + (v_ref_ned_m_s[i] + 0.5 * a_ref_ned_m_s2[i] * h) * h
              for i in range(3))
    v = tuple(v_ref_ned_m_s[i] + a_ref_ned_m_s2[i] * h for i in range(3))
    return p, v  # type: ignore[return-value]


def interval_force(p: PredictorParams, s: PredictorState, p_ned_m: Vec3, v_ned_m_s: Vec3,
                   r_body_to_ned: Mat3, force_hat_n: Vec3, t_new_s: float) -> Vec3:
    """The thrust force the model says acted on average from the sample at ``s.t_s`` (p, v, R)
    to the next sample at ``t_new_s``, N: m_o (v_model(t_new) - v) / h - F_hat - m_o g e3.

    For the disturbance observer run once per sample (Measurement.t_do_s): its residual over
    the interval is then m_o (v_measured(t_new) - v_model(t_new)) / h + D_hat, the model's own
    error.  Call it before advancing ``s`` to the new sample (it needs the model at ``s.t_s``).
    """
    assert s.t_s is not None
    h = t_new_s - s.t_s
    if h <= 0.0:
        return force_at_vehicle(s, r_body_to_ned)
    _, v1, _, _, _ = _integrate(p, s, s.t_s, t_new_s, p_ned_m, v_ned_m_s, r_body_to_ned,
                                s.omega_act_rad_s, s.thrust_act_n, force_hat_n)
    m_o = p.m_o_kg
    return (m_o * (v1[0] - v_ned_m_s[0]) / h - force_hat_n[0],
            m_o * (v1[1] - v_ned_m_s[1]) / h - force_hat_n[1],
            m_o * (v1[2] - v_ned_m_s[2]) / h - force_hat_n[2] - m_o * p.g_m_s2)


def predicted_measurement(p: PredictorParams, s: PredictorState, m: Measurement,
                          v_ref_ned_m_s: Vec3, a_ref_ned_m_s2: Vec3, force_hat_n: Vec3,
                          age_s: float = 0.0,
                          force_interval_n: Vec3 | None = None) -> Measurement:
    """The controller's input for a command that acts ``p.horizon_s`` from now.

    ``m`` is the newest state sample, measured at ``s.t_s`` (``s`` advanced to it) and ``age_s``
    old now (0: it is the current sample; > 0: no newer sample yet, as over a slow or lossy
    downlink: the model bridges the gap, driven by the commands sent since).  Its reference
    fields are the reference *now*; ``v_ref_ned_m_s`` and ``a_ref_ned_m_s2`` are p_d_dot and
    p_d_ddot now.  The result carries the state predicted to now + horizon, the reference
    extrapolated to the same instant and, for the disturbance observer (27)-(28), the measured
    velocity with the force acting at the sample; or, given ``force_interval_n`` (see
    :func:`interval_force`), that force and the sample's time, so (27) steps once per sample.
    """
    pp, vp, rp = predict(p, s, m.p_ned_m, m.v_ned_m_s, m.r_body_to_ned, force_hat_n,
                         max(age_s, 0.0) + p.horizon_s)
    p_ref, v_ref = extrapolate_reference(m.p_ref_ned_m, v_ref_ned_m_s, a_ref_ned_m_s2,
                                         p.horizon_s)
    if force_interval_n is None:
        f_do, t_do = force_at_vehicle(s, m.r_body_to_ned), None
    else:
        f_do, t_do = force_interval_n, s.t_s
    return Measurement(pp, vp, rp, p_ref, v_ref if m.v_ref_ned_m_s is not None else None,
                       m.v_ned_m_s, f_do, a_ref_ned_m_s2, t_do)


class Blend(NamedTuple):
    """The jump a new state sample made in the predicted position and velocity, phased out.

    Between samples the model bridges from the newest one; when the next arrives, the model's
    error over the interval (unmodelled disturbance, mass error) shows as a step in the
    predicted state, and a step in p, v is a spike in the derivatives filters (17) and (31)
    take, i.e. in Omega_hat, i.e. an event of (36) per sample and then some.  Instead the
    prediction keeps on from where it was and closes the step exponentially (``tau_s``).
    """

    t_s: float  # when the step was taken, s
    dp_m: Vec3  # old prediction - new prediction of p at t_s, m
    dv_m_s: Vec3  # ... of v, m/s


def _fade(b: Blend | None, tau_s: float, t_s: float) -> float:
    if b is None or tau_s <= 0.0:
        return 0.0
    return math.exp(-max(t_s - b.t_s, 0.0) / tau_s)


def blend_step(b: Blend | None, tau_s: float, t_s: float, old: Measurement,
               new: Measurement) -> Blend:
    """The offset to carry when the prediction from a new sample (``new``) replaces the one
    from the previous sample (``old``), both for time ``t_s``; what is left of ``b`` carries on."""
    k = _fade(b, tau_s, t_s)
    dp0, dv0 = (b.dp_m, b.dv_m_s) if b is not None else (ZERO3, ZERO3)
    return Blend(t_s,
                 tuple(old.p_ned_m[i] - new.p_ned_m[i] + k * dp0[i] for i in range(3)),  # type: ignore[arg-type]
                 tuple(old.v_ned_m_s[i] - new.v_ned_m_s[i] + k * dv0[i] for i in range(3)))  # type: ignore[arg-type]


def blended(m: Measurement, b: Blend | None, tau_s: float, t_s: float) -> Measurement:
    """``m`` with what is left of the offset ``b`` at ``t_s`` added to p and v."""
    k = _fade(b, tau_s, t_s)
    if k == 0.0 or b is None:
        return m
    return m._replace(
        p_ned_m=(m.p_ned_m[0] + k * b.dp_m[0], m.p_ned_m[1] + k * b.dp_m[1],
                 m.p_ned_m[2] + k * b.dp_m[2]),
        v_ned_m_s=(m.v_ned_m_s[0] + k * b.dv_m_s[0], m.v_ned_m_s[1] + k * b.dv_m_s[1],
                   m.v_ned_m_s[2] + k * b.dv_m_s[2]))


class Sample(NamedTuple):
    """A state sample as measured: p (m), v (m/s), R body->NED, and its autopilot time (s).

    ``r_t_s``: when the attitude was measured, if not at ``t_s`` (None: at ``t_s``), with the
    body rates measured with it (``omega_frd_rad_s``, or None).  PX4 and the mock send
    ATTITUDE_QUATERNION and LOCAL_POSITION_NED as two streams, each at its own phase: at the
    10-15 Hz a radio's downlink plan leaves, tens of ms apart, a tenth of a radian at 3 rad/s.
    :func:`attitude_at_sample` carries the attitude to ``t_s``."""

    p_ned_m: Vec3
    v_ned_m_s: Vec3
    r_body_to_ned: Mat3
    t_s: float
    omega_frd_rad_s: Vec3 | None = None
    r_t_s: float | None = None


def attitude_at_sample(p: PredictorParams, s: PredictorState, sample: Sample) -> Sample:
    """``sample`` with its attitude carried from ``r_t_s`` to ``t_s``: from the measured rates
    (or the model's) on, towards the commands in effect, as the model's rate loop would (``s``:
    the model at or before ``r_t_s``).  An attitude newer than the position is carried back
    on the model's rates at ``t_s``.  Unchanged without ``r_t_s``.

    Measured (the demo's radio flight in virtual time, companion/sim/linked.py, the attitude
    stream 31 ms behind the position's, six link profiles x four seeds): 19 of 24 landed
    without it, 24 of 24 with it (docs/link-emulator.md)."""
    ta = sample.r_t_s
    if ta is None or s.t_s is None:
        return sample
    if ta > sample.t_s:  # the attitude came from a later tick than the position
        om = advance(p, s, sample.t_s).omega_act_rad_s
        r = _rotate(sample.r_body_to_ned, om, sample.t_s - ta)
        return sample._replace(r_body_to_ned=r, r_t_s=None)
    sa = advance(p, s, ta)
    if ta == sample.t_s or sa.t_s is None or sa.t_s > ta:  # nothing to carry, or no model
        return sample._replace(r_t_s=None)
    om = sample.omega_frd_rad_s if sample.omega_frd_rad_s is not None else sa.omega_act_rad_s
    _, _, r, _, _ = _integrate(p, sa, ta, sample.t_s, sample.p_ned_m, sample.v_ned_m_s,
                               sample.r_body_to_ned, om, sa.thrust_act_n, ZERO3)
    return sample._replace(r_body_to_ned=r, r_t_s=None)


class BridgeState(NamedTuple):
    """What bridging keeps between control steps (see :func:`bridged_measurement`)."""

    sample: Sample | None = None  # the newest sample
    force_interval_n: Vec3 | None = None  # the model's thrust force over the interval it closed
    blend: Blend | None = None


def bridged_measurement(p: PredictorParams, b: BridgeState, s: PredictorState, sample: Sample,
                        ref: Measurement, v_ref_ned_m_s: Vec3, t_now_s: float, force_hat_n: Vec3,
                        blend_tau_s: float) -> tuple[Measurement, BridgeState, PredictorState]:
    """The controller's input at ``t_now_s`` from the newest state ``sample``, however old.

    For state samples slower than the control steps (a narrow or lossy downlink): each step
    predicts from the newest sample over its age plus the horizon; a new sample closes the
    previous interval for the disturbance observer (:func:`interval_force`, Measurement.t_do_s)
    and its step against the old prediction is phased out over ``blend_tau_s`` (:class:`Blend`;
    0: no phasing).  ``ref`` carries the reference now (p_ref, v_ref for the controller,
    a_ref); ``v_ref_ned_m_s`` is p_d_dot now.  Returns the measurement and the new bridge and
    predictor states (``s`` is advanced to the sample's time here).
    """
    old = b.sample
    new = old is None or sample.t_s != old.t_s
    f_int, blend, old_s = b.force_interval_n, b.blend, None
    if new:
        sample = attitude_at_sample(p, s, sample)
    elif old is not None:
        sample = old  # the same sample again: its attitude is carried already
    if new and old is not None and s.t_s is not None and sample.t_s > old.t_s:
        f_int = interval_force(p, s, old.p_ned_m, old.v_ned_m_s, old.r_body_to_ned, force_hat_n,
                               sample.t_s)
        old_s = s
    s = advance(p, s, sample.t_s)
    a_ref = ref.a_ref_ned_m_s2

    def at(smp: Sample, st: PredictorState, f: Vec3 | None) -> Measurement:
        m = Measurement(smp.p_ned_m, smp.v_ned_m_s, smp.r_body_to_ned, ref.p_ref_ned_m,
                        ref.v_ref_ned_m_s, a_ref_ned_m_s2=a_ref)
        return predicted_measurement(p, st, m, v_ref_ned_m_s, a_ref, force_hat_n,
                                     age_s=t_now_s - smp.t_s, force_interval_n=f)

    meas = at(sample, s, f_int if f_int is not None else force_at_vehicle(s, sample.r_body_to_ned))
    if blend_tau_s > 0.0:
        if old_s is not None and old is not None:
            blend = blend_step(blend, blend_tau_s, t_now_s, at(old, old_s, None), meas)
        meas = blended(meas, blend, blend_tau_s, t_now_s)
    return meas, BridgeState(sample, f_int, blend), s
