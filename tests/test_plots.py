"""The paper's figures: what each one draws and how it is labelled (data and labels, not pixels)."""

import math

import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.plots import (
    D_ESTIMATED_LABEL,
    D_EXTERNAL_LABEL,
    FRD_RATE_AXES,
    Series,
    compound_disturbance_n,
    fig_disturbance,
    fig_ep,
    fig_omega,
)

G = 9.81


def _series(n=50, **kw):
    t = np.linspace(0.0, 1.0, n)
    z3 = np.zeros((n, 3))
    base = dict(t_s=t, p_ned_m=z3, p_d_ned_m=z3, e_p_m=z3 + 0.01, thrust_n=np.full(n, 5.2),
                omega_frd_rad_s=np.column_stack([np.sin(t), np.cos(t), t]), theta_norm=t,
                d_hat_n=z3 + [0.0, 0.0, 0.8], d_true_n=z3 + [0.0, 0.0, 0.78], tx_t_s=t[::5])
    base.update(kw)
    return Series(**base)


def _legend(ax):
    return [x.get_text() for x in ax.get_legend().get_texts()]


def test_body_rates_are_labelled_roll_pitch_yaw_in_frd_not_ned():
    fig = fig_omega(_series(), "t")
    ax = fig.axes[0]
    assert _legend(ax) == list(FRD_RATE_AXES)
    assert all("FRD" in name for name in _legend(ax))
    assert not any(x in " ".join(_legend(ax)) for x in ("(N)", "(E)", "(D)"))
    assert "FRD" in ax.get_ylabel()
    s = _series()
    for i, line in enumerate(ax.get_lines()):
        assert np.array_equal(line.get_ydata(), s.omega_frd_rad_s[:, i])
    plt.close(fig)


def test_inertial_errors_keep_their_ned_labels():
    fig = fig_ep(_series(), "t")
    assert _legend(fig.axes[0]) == ["x (N)", "y (E)", "z (D)"]
    plt.close(fig)


def test_the_disturbance_figure_draws_d_hat_against_what_it_estimates_and_md_apart():
    n = 50
    ext = np.zeros((n, 3)) + [0.1, 0.0, -0.05]
    s = _series(n, d_external_n=ext)
    fig = fig_disturbance(s, "t")
    z = fig.axes[2]
    lines = {ln.get_label(): ln.get_ydata() for ln in z.get_lines()}
    assert np.array_equal(lines[D_ESTIMATED_LABEL], s.d_true_n[:, 2])
    assert np.array_equal(lines[r"$\hat D$ (28)"], s.d_hat_n[:, 2])
    assert np.array_equal(lines[D_EXTERNAL_LABEL], ext[:, 2])
    assert set(_legend(fig.axes[0])) == {D_ESTIMATED_LABEL, D_EXTERNAL_LABEL, r"$\hat D$ (28)"}
    plt.close(fig)


def test_hover_with_a_heavier_vehicle_leaves_about_0_8_n_to_d_hat():
    """Case 2: m = 0.53 kg, m_o = 0.45 kg, no wind, hover (f = -m g e3): D = 0.08 kg x g."""
    m, m_o = 0.53, 0.45
    d = compound_disturbance_n(np.zeros((1, 3)), np.array([[0.0, 0.0, -m * G]]), m, m_o)
    assert d[0] == pytest.approx([0.0, 0.0, (m - m_o) * G])
    assert d[0, 2] == pytest.approx(0.785, abs=1e-3)
    with_fuzzy = compound_disturbance_n(np.zeros((1, 3)), np.array([[0.0, 0.0, -m * G]]), m, m_o,
                                        np.array([[0.0, 0.0, 0.3]]))
    assert with_fuzzy[0, 2] == pytest.approx(0.785 - 0.3, abs=1e-3)


finite = st.floats(-20, 20, allow_nan=False)


@given(st.lists(finite, min_size=3, max_size=3), st.lists(finite, min_size=3, max_size=3),
       st.floats(0.2, 3.0), st.floats(0.2, 3.0))
def test_compound_equals_the_lumped_term_of_22(d, f, m, m_o):
    """m_o d + (m_o/m - 1) f = m d + dm (g e3 - v_dot), v_dot from (1b): one quantity, two forms."""
    d, f = np.array(d), np.array(f)
    v_dot = f / m + G * np.array([0.0, 0.0, 1.0]) + d
    lumped = m * d + (m - m_o) * (G * np.array([0.0, 0.0, 1.0]) - v_dot)
    got = compound_disturbance_n(d[None], f[None], m, m_o)[0]
    assert np.allclose(got, lumped, atol=1e-9 * (1 + np.abs(lumped).max()))
    assert math.isfinite(got.sum())
