"""SDC factorisations: the symbolic proof, and what it rejects."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from lagrange_route import derive_equations, numerators, paper_numerator, prove_numerator

from flmgen.errors import DerivationError


@pytest.mark.parametrize("n", [1, 2, 3])
def test_both_parameterisations_are_proven(n):
    eqs = derive_equations(n)
    nums = numerators(eqs)
    x = sp.Matrix(eqs.syms.x)
    target = -(eqs.h + eqs.K * sp.Matrix(eqs.syms.q))
    for N in nums.values():
        assert (N * x - target).applyfunc(sp.expand) == sp.zeros(n + 1, 1)
    # They really are different factorisations (the blend is not trivial).
    assert nums["christoffel"] != nums["paper"]


def test_paper_split_layout():
    """Section 5: centrifugal terms on the theta_dot column, Coriolis on the delta_dot columns."""
    eqs = derive_equations(2)
    N2 = paper_numerator(eqs)
    thd = eqs.syms.qd[0]
    assert N2[0, 1] == 0                      # theta row: nothing on the theta_dot column
    for r in (1, 2):                          # delta rows: only theta_dot on the theta_dot column
        assert N2[r, 1] != 0 and sp.expand(N2[r, 1]).has(thd)
        assert N2[r, 3] == 0 and N2[r, 5] == 0


def test_proof_rejects_a_wrong_factorisation():
    eqs = derive_equations(2)
    N = numerators(eqs)["christoffel"].copy()
    N[1, 2] += sp.Rational(1, 1000)           # a tiny error in one coefficient
    with pytest.raises(DerivationError, match="not exact"):
        prove_numerator(eqs, N, "altered")


@pytest.mark.parametrize("alpha", [0.0, 0.25, 1.0])
def test_generated_sdc_identity_at_random_states(flm2, alpha):
    rng = np.random.default_rng(7)
    X = rng.normal(size=(6, 200)) * np.array([3, 5, 0.02, 2, 0.005, 3])[:, None]
    U = rng.normal(size=(1, 200))
    A, B = flm2.sdc(X, alpha)
    lhs = np.einsum("ijk,jk->ik", A, X) + np.einsum("ijk,jk->ik", B, U)
    rhs = flm2.f(X, U)
    assert np.allclose(lhs, rhs, rtol=1e-11, atol=1e-11 * np.abs(rhs).max())
    # the batch agrees with single calls
    A5, B5 = flm2.sdc(X[:, 5], alpha)
    assert np.allclose(A5, A[..., 5]) and np.allclose(B5, B[..., 5])
