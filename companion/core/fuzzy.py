"""Fuzzy logic system (10)-(13) and adaptive law (34).

Rule k (k = 1..l) uses the Gaussian set (11) with centre ``c_k`` and width ``xi`` on *every*
input of Z = [e_p, e_v, g e3] in R^9 (docs/interpretations.md 5), so its firing strength is

    prod_i exp(-(z_i - c_k)^2 / xi^2) = exp(-(S2 - 2 c_k S1 + n c_k^2) / xi^2),

with S1 = sum z_i and S2 = sum z_i^2: one exponential per rule instead of n.  The basis (12) is
the normalized vector of strengths, computed as a softmax of the exponents (subtracting the
largest one), which is the same number as (12) but never underflows to 0/0 for large errors.

Theta_hat is l x 3 (one weight vector per NED axis), stored flat: index ``3 * k + axis``.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

Vec3 = tuple[float, float, float]

# Above this many rules the step uses the numpy versions below: per-call overhead is then
# smaller than the per-rule cost of scalar Python, and the cost stays flat as rules grow.
VECTOR_RULES = 40


def fuzzy_basis(z: Sequence[float], centers: Sequence[float], inv_width_sq: float) -> tuple[float, ...]:
    """varpi(Z) of (12) for rules with one centre per rule on every input; sums to 1.

    The common factor exp(-S2 / xi^2) cancels in the normalization (12), so only
    2 c_k S1 / xi^2 - n c_k^2 / xi^2 is exponentiated, shifted by its maximum.
    """
    a = 2.0 * sum(z) * inv_width_sq
    b = len(z) * inv_width_sq
    exps = [a * c - b * c * c for c in centers]
    top = max(exps)
    w = [math.exp(e - top) for e in exps]
    inv = 1.0 / sum(w)
    return tuple([x * inv for x in w])


def theta_dot_varpi(theta: Sequence[float], varpi: Sequence[float]) -> Vec3:
    """Theta_hat^T varpi(Z): the fuzzy approximation (13) of each axis (N)."""
    x = y = z = 0.0
    j = 0
    for wk in varpi:
        x += theta[j] * wk
        y += theta[j + 1] * wk
        z += theta[j + 2] * wk
        j += 3
    return (x, y, z)


def adapt(
    theta: Sequence[float], varpi: Sequence[float], e_v: Vec3, gamma: float, sigma: float,
    sign: float, dt_s: float,
) -> tuple[float, ...]:
    """Integrate adaptive law (34) over ``dt_s`` with varpi and e_v held (exact for Gamma = g I).

    printed (sign = -1):   Theta_i_dot = -Gamma (varpi e_v,i + sigma Theta_i)
    Lyapunov (sign = +1):  Theta_i_dot =  Gamma (varpi e_v,i - sigma Theta_i)
    Both are  Theta_i_dot = -gamma sigma Theta_i + sign gamma varpi e_v,i  with solution
    Theta(t+h) = Theta e^{-gamma sigma h} + sign (1 - e^{-gamma sigma h}) / sigma varpi e_v,i.
    """
    if dt_s <= 0.0:
        return tuple(theta)
    decay = math.exp(-gamma * sigma * dt_s)
    gain = sign * (1.0 - decay) / sigma
    gx, gy, gz = gain * e_v[0], gain * e_v[1], gain * e_v[2]
    out = []
    append = out.append
    j = 0
    for wk in varpi:
        append(theta[j] * decay + gx * wk)
        append(theta[j + 1] * decay + gy * wk)
        append(theta[j + 2] * decay + gz * wk)
        j += 3
    return tuple(out)


def theta_norm(theta: Sequence[float]) -> float:
    """Frobenius norm of Theta_hat (Figs 6 and 13)."""
    if isinstance(theta, np.ndarray):
        return float(np.sqrt(theta @ theta))
    return math.sqrt(sum(x * x for x in theta))


def fuzzy_basis_np(z: Sequence[float], centers: Sequence[float], inv_width_sq: float) -> np.ndarray:
    """``fuzzy_basis`` for many rules, as a numpy vector (same numbers)."""
    c = np.asarray(centers)
    e = (2.0 * sum(z) * inv_width_sq) * c - (len(z) * inv_width_sq) * c * c
    w = np.exp(e - e.max())
    return w / w.sum()


def theta_dot_varpi_np(theta: Sequence[float], varpi: np.ndarray) -> Vec3:
    """``theta_dot_varpi`` for many rules (Theta_hat flat, l x 3)."""
    tv = varpi @ np.asarray(theta).reshape(-1, 3)
    return (float(tv[0]), float(tv[1]), float(tv[2]))


def adapt_np(
    theta: Sequence[float], varpi: Sequence[float], e_v: Vec3, gamma: float, sigma: float,
    sign: float, dt_s: float,
) -> np.ndarray:
    """``adapt`` for many rules; returns Theta_hat flat as a new (never mutated) array."""
    if dt_s <= 0.0:
        return np.asarray(theta, dtype=float)
    decay = math.exp(-gamma * sigma * dt_s)
    gain = sign * (1.0 - decay) / sigma
    return np.asarray(theta) * decay + gain * np.outer(np.asarray(varpi), e_v).ravel()
