"""Fuzzy basis (11)-(12) and adaptive law (34)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.core.fuzzy import adapt, fuzzy_basis, theta_dot_varpi
from tests.core.reference_step import basis_literal

CENTERS = (-2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0)
z9 = st.tuples(*(st.floats(-50, 50, allow_nan=False),) * 9)


@given(z9)
def test_basis_sums_to_one_and_is_positive(z):
    w = fuzzy_basis(z, CENTERS, 0.5)
    assert math.isclose(sum(w), 1.0, rel_tol=1e-12)
    assert all(x >= 0.0 for x in w)


@given(st.tuples(*(st.floats(-2, 2, allow_nan=False),) * 6))
def test_basis_equals_the_product_of_memberships(small):
    z = small + (0.0, 0.0, 9.81)
    np.testing.assert_allclose(fuzzy_basis(z, CENTERS, 0.5),
                               basis_literal(np.array(z), np.array(CENTERS), 2.0), rtol=1e-9)


def test_basis_survives_huge_errors_where_the_literal_formula_is_0_over_0():
    z = (1e3,) * 6 + (0.0, 0.0, 9.81)
    w = fuzzy_basis(z, CENTERS, 0.5)
    assert math.isclose(sum(w), 1.0) and w[-1] == pytest.approx(1.0)


def test_adaptive_law_exact_solution_and_signs():
    varpi = fuzzy_basis((0.0,) * 8 + (9.81,), CENTERS, 0.5)
    e_v = (0.1, -0.2, 0.3)
    theta0 = (0.0,) * 27
    # Lyapunov sign: Theta grows along +varpi e_v; printed: along -varpi e_v
    up = adapt(theta0, varpi, e_v, 5.0, 0.2, +1.0, 0.01)
    down = adapt(theta0, varpi, e_v, 5.0, 0.2, -1.0, 0.01)
    np.testing.assert_allclose(up, [-x for x in down])
    tv = theta_dot_varpi(up, varpi)
    assert tv[0] > 0 and tv[1] < 0 and tv[2] > 0
    # many small steps equal one big one (exact for held inputs)
    a = theta0
    for _ in range(100):
        a = adapt(a, varpi, e_v, 5.0, 0.2, +1.0, 0.001)
    np.testing.assert_allclose(a, adapt(theta0, varpi, e_v, 5.0, 0.2, +1.0, 0.1), rtol=1e-10)
    # sigma leakage: with e_v = 0 the weights decay as exp(-gamma sigma t)
    d = adapt(up, varpi, (0.0, 0.0, 0.0), 5.0, 0.2, +1.0, 1.0)
    np.testing.assert_allclose(d, [x * math.exp(-1.0) for x in up], rtol=1e-12)


@given(st.integers(1, 200), st.tuples(*(st.floats(-3, 3, allow_nan=False),) * 6),
       st.tuples(*(st.floats(-1, 1, allow_nan=False),) * 3))
def test_numpy_path_for_many_rules_gives_the_same_numbers(n, small, e_v):
    from companion.core.fuzzy import adapt_np, fuzzy_basis_np, theta_dot_varpi_np

    centers = tuple(-2.0 + 4.0 * k / max(n - 1, 1) for k in range(n))
    z = small + (0.0, 0.0, 9.81)
    w = fuzzy_basis(z, centers, 0.5)
    np.testing.assert_allclose(fuzzy_basis_np(z, centers, 0.5), w, rtol=1e-12, atol=1e-300)
    theta = tuple(np.linspace(-1, 1, 3 * n))
    np.testing.assert_allclose(theta_dot_varpi_np(theta, np.array(w)), theta_dot_varpi(theta, w),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(adapt_np(theta, w, e_v, 5.0, 0.2, 1.0, 0.001),
                               adapt(theta, w, e_v, 5.0, 0.2, 1.0, 0.001), rtol=1e-12, atol=1e-15)
