"""Math identities the controller and the plant rely on."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.frames import cross, mat_vec, q_wxyz_from_rotation, rotation_from_q_wxyz, skew
from sitl_mock import dynamics

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
vec = st.tuples(finite, finite, finite)


@given(vec, vec)
def test_skew_matrix_times_vector_is_cross_product(a, b):
    np.testing.assert_allclose(mat_vec(skew(a), b), np.cross(a, b), rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), rtol=1e-12, atol=1e-6)


@given(st.tuples(*(st.floats(-1, 1, allow_nan=False),) * 4).filter(
    lambda q: sum(x * x for x in q) > 1e-3))
def test_quaternion_rotation_round_trip_is_orthonormal(q):
    r = np.array(rotation_from_q_wxyz(q)).reshape(3, 3)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert math.isclose(np.linalg.det(r), 1.0, abs_tol=1e-12)
    r2 = np.array(rotation_from_q_wxyz(q_wxyz_from_rotation(tuple(r.ravel())))).reshape(3, 3)
    np.testing.assert_allclose(r2, r, atol=1e-12)


def test_zero_quaternion_is_refused():
    import pytest

    with pytest.raises(ValueError):
        rotation_from_q_wxyz((0.0, 0.0, 0.0, 0.0))


def test_rotation_stays_orthonormal_over_a_long_run():
    """1e5 steps of random body rates: R R^T = I and det R = 1 to rounding."""
    rng = np.random.default_rng(0)
    params = dynamics.PlantParams()
    x = dynamics.initial_state()
    rates = rng.normal(0.0, 3.0, size=(100_000, 3))
    for w in rates:
        x = dynamics.step(params, x, 5.2, tuple(w), 0.001, rng)
    r = np.array(x.r_body_to_ned).reshape(3, 3)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(r) - 1.0) < 1e-12


@settings(max_examples=50)
@given(vec, st.floats(0.0, 0.05))
def test_exponential_map_matches_constant_rate_rotation(w, dt):
    """One Rodrigues step equals scipy's rotation of the rotation vector w dt."""
    from scipy.spatial.transform import Rotation

    w = tuple(x / 100.0 for x in w)
    x = dynamics.step(dynamics.PlantParams(), dynamics.initial_state(), 0.0, w, max(dt, 1e-6),
                      np.random.default_rng(0))
    expected = Rotation.from_rotvec(np.array(w) * max(dt, 1e-6)).as_matrix()
    np.testing.assert_allclose(np.array(x.r_body_to_ned).reshape(3, 3), expected, atol=1e-12)
