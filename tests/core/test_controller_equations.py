"""The fused scalar step equals a literal numpy transcription of the paper's equations."""

import numpy as np
import pytest

from companion.config import load_config, replace_section
from companion.core.controller import Measurement, init_state, step
from companion.params import controller_params
from sitl_mock import dynamics
from tests.core.reference_step import ReferenceController


@pytest.mark.parametrize("case", [1, 2])
@pytest.mark.parametrize("law", ["printed", "lyapunov"])
def test_fused_step_matches_literal_equations_in_closed_loop(case, law):
    cfg = load_config(f"configs/paper_case{case}.toml")
    cfg = replace_section(cfg, "fuzzy", law=law)
    cp = controller_params(cfg)
    plant = dynamics.PlantParams(mass_kg=0.53, disturbance=case == 2)
    rng = np.random.default_rng(3)
    x = dynamics.initial_state(cfg.simulation.p0_ned_m)
    dt = 0.001
    state = None
    ref = None
    for k in range(1500):
        t = k * dt
        p_ref = (np.sin(t), np.cos(t), 2 + 0.5 * np.sin(t))
        m = Measurement(x.p_ned_m, x.v_ned_m_s, x.r_body_to_ned, p_ref)
        if state is None:
            state = init_state(cp, m, 0.0)
            ref = ReferenceController(cp, state)
            held = state.omega_held_rad_s
            state, out = step(cp, state, m, 0.0)
            lit = ref.step(m, 0.0, held, 0.0)
        else:
            held = state.omega_held_rad_s
            state, out = step(cp, state, m, dt)
            lit = ref.step(m, dt, held, None)
        np.testing.assert_allclose(out.thrust_cmd_n, lit["T"], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(out.omega_hat_rad_s, lit["omega_hat"], rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(out.trigger_value, lit["value"], rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(out.d_hat_n, lit["D_hat"], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(out.e_v_m_s, lit["e_v"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(out.r3d, lit["r3d"], rtol=1e-9, atol=1e-12)
        ref.set_applied(out.thrust_n, lit["r3"])
        x = dynamics.step(plant, x, out.thrust_n, out.omega_frd_rad_s, dt, rng)
    assert len(state.theta) == 27
