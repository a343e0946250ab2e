"""High-gain observer (20)."""

import math

import numpy as np
import pytest

from companion.core.observer import ObserverState, observer_step, velocity_estimate

EPS, LAM = 0.08, 1.6


def test_at_rest_on_a_constant_reference_stays_at_rest():
    s = ObserverState((1.0, 2.0, 3.0), (0.0, 0.0, 0.0))
    for _ in range(1000):
        s = observer_step(EPS, LAM, s, (1.0, 2.0, 3.0), 0.001)
    assert velocity_estimate(EPS, s) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_discretization_is_exact_for_a_held_input():
    """Ten 1 ms steps equal one 10 ms step when the input is held: no Euler error."""
    a = b = ObserverState((0.0, 1.0, 2.2), (0.0, 0.0, 0.0))
    u = (0.3, -0.7, 2.0)
    for _ in range(10):
        a = observer_step(EPS, LAM, a, u, 0.001)
    b = observer_step(EPS, LAM, b, u, 0.010)
    np.testing.assert_allclose(a.pi1_m + a.pi2_m, b.pi1_m + b.pi2_m, rtol=1e-12, atol=1e-14)


def test_zero_step_changes_nothing():
    s = ObserverState((0.1, 0.2, 0.3), (0.4, 0.5, 0.6))
    assert observer_step(EPS, LAM, s, (9.0, 9.0, 9.0), 0.0) == s


@pytest.mark.parametrize("omega", [0.5, 1.0, 2.0])
def test_velocity_of_a_sinusoid_converges_within_the_filter_bound(omega):
    """p_d = sin(w t): after the transient, |v_hat - w cos(w t)| <= w |1 - H(jw)| (+1 %), with
    H(s) = 1 / (eps^2 s^2 + lambda1 eps s + 1) the observer's velocity transfer function."""
    dt = 0.001
    s = ObserverState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    h = 1.0 / complex(1.0 - (EPS * omega) ** 2, LAM * EPS * omega)
    bound = omega * abs(1.0 - h) * 1.01 + 1e-4
    worst = 0.0
    for k in range(1, 12000):
        t = k * dt
        s = observer_step(EPS, LAM, s, (math.sin(omega * t), 0.0, 0.0), dt)
        if t > 3.0:
            # ZOH delays the held sample by dt / 2: compare with the derivative at that instant
            worst = max(worst, abs(velocity_estimate(EPS, s)[0] - omega * math.cos(omega * (t - dt / 2))))
    assert worst <= bound
    assert worst > 0.2 * bound  # the bound is tight: the estimate is the filtered derivative
