"""The low-pass on Omega_hat (37) ahead of the trigger (36) and of the sent rates
([vehicle] rate_command_filter_hz, docs/px4-sitl.md section 3b)."""

import math

import numpy as np

from companion.config import load_config, replace_section
from companion.core.controller import Measurement, init_state, step
from companion.params import controller_params

LEVEL = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def _params(filter_hz: float):
    cfg = load_config("configs/px4_sitl.toml")
    cfg = replace_section(cfg, "vehicle", rate_command_filter_hz=filter_hz, rate_lead_scale=0.0)
    return controller_params(cfg)


def _hover_with_estimate_noise(cp, n_steps: int = 2500, dt: float = 0.008, seed: int = 7):
    """A vehicle hovering on the reference while its estimate jitters as EKF2's does
    (2 mm of position, 1.5 cm/s of velocity per 8 ms sample): the same inputs for every cp."""
    rng = np.random.default_rng(seed)
    p_ref = (0.0, 1.0, -2.0)
    state = None
    outs = []
    for _k in range(n_steps):
        noise_p = rng.normal(0.0, 0.002, 3)
        noise_v = rng.normal(0.0, 0.015, 3)
        m = Measurement(tuple(p_ref[i] + noise_p[i] for i in range(3)),
                        tuple(noise_v), LEVEL, p_ref, (0.0, 0.0, 0.0))
        if state is None:
            state = init_state(cp, m, 0.0)
            state, out = step(cp, state, m, 0.0)
        else:
            state, out = step(cp, state, m, dt)
        outs.append(out)
    return outs


def test_the_sent_rates_are_the_first_order_low_pass_of_omega_hat():
    cp = _params(10.0)
    outs = _hover_with_estimate_noise(cp, 600)
    c = 1.0 - math.exp(-2.0 * math.pi * 10.0 * 0.008)
    lpf = np.array(outs[0].omega_hat_rad_s)
    sent = 0
    for out in outs[1:]:
        lpf = lpf + c * (np.array(out.omega_hat_rad_s) - lpf)
        if out.transmit:
            sent += 1
            np.testing.assert_allclose(out.omega_frd_rad_s, lpf, rtol=1e-12, atol=1e-12)
    assert sent > 5


def test_the_filter_off_sends_omega_hat_itself():
    outs = _hover_with_estimate_noise(_params(0.0), 300)
    sent = [o for o in outs if o.transmit]
    assert sent and all(o.omega_frd_rad_s == o.omega_hat_rad_s for o in sent)


def test_the_filter_keeps_estimate_noise_from_firing_the_trigger():
    raw = _hover_with_estimate_noise(_params(0.0))
    filtered = _hover_with_estimate_noise(_params(10.0))
    n_raw = sum(o.transmit for o in raw)
    n_filtered = sum(o.transmit for o in filtered)
    assert n_filtered < 0.5 * n_raw, (n_raw, n_filtered)
    # and what is sent is quieter: the rates PX4 integrates into attitude between events
    std_raw = np.std([o.omega_frd_rad_s[0] for o in raw])
    std_filtered = np.std([o.omega_frd_rad_s[0] for o in filtered])
    assert std_filtered < std_raw
