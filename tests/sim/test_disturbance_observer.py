"""Disturbance observer (27)-(28) on a constant disturbance, in closed loop."""

import numpy as np

from companion.config import load_config, replace_section
from companion.core.controller import Measurement, init_state, step
from companion.params import controller_params
from sitl_mock import dynamics


def test_observer_converges_to_a_constant_disturbance_and_tracking_holds():
    # every step transmitted, so what is tested is the observer and not the trigger's hold
    cfg = replace_section(load_config("configs/paper_case2.toml"), "trigger",
                          transmit="periodic", periodic_hz=1000.0)
    cp = controller_params(cfg)
    plant = dynamics.PlantParams(mass_kg=0.53, disturbance=False)  # d stays where it is put
    d = (0.8, -0.5, 0.6)  # m/s^2, constant
    x = dynamics.initial_state((0.0, 1.0, 2.0))._replace(d_ned_m_s2=d)
    rng = np.random.default_rng(0)
    dt = 0.001
    state = None
    errs, est, truth = [], [], []
    for _ in range(8000):
        m = Measurement(x.p_ned_m, x.v_ned_m_s, x.r_body_to_ned, (0.0, 1.0, 2.0))  # hover point
        if state is None:
            state = init_state(cp, m, 0.0)
            state, out = step(cp, state, m, 0.0)
        else:
            state, out = step(cp, state, m, dt)
        r = x.r_body_to_ned
        f = [-out.thrust_n * r[i] for i in (2, 5, 8)]
        truth.append([cp.m_o_kg * d[i] + (cp.m_o_kg / plant.mass_kg - 1) * f[i]
                      - out.varpi_theta_n[i] for i in range(3)])
        est.append(out.d_hat_n)
        errs.append(np.linalg.norm(out.e_p_m))
        x = dynamics.step(plant, x, out.thrust_n, out.omega_frd_rad_s, dt, rng)
    est, truth = np.array(est), np.array(truth)
    np.testing.assert_allclose(est[-1000:], truth[-1000:], atol=0.01)
    # the disturbance is not negligible: without compensation it would move the vehicle
    assert np.linalg.norm(truth[-1]) > 0.4
    assert max(errs[-1000:]) < 0.01
