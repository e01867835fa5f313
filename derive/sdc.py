"""State-dependent-coefficient (SDC) factorisations x' = A(x) x + B(x) u, proven exact.

With M(q) kept symbolic and solved numerically, the state equations (paper
eq. 11) are

    x'_{2k}   = x_{2k+1}                          (q'_k)
    x'_{2k+1} = [M^{-1} (-h - K q + e_1 u)]_k      (q''_k)

so an SDC factorisation is fixed by a *numerator* matrix N(x), (NQ, NS), with

    N(x) x = -h(q, q') - K q       identically,

and then A(x) = [selection rows; M^{-1} N(x)], B(x) = [0; M^{-1} e_1]. The
identity is proven here by symbolic expansion before anything is emitted.

Parameterisations
-----------------
``christoffel`` (A_1)
    -C(q, q') on the velocity columns, with C from Christoffel symbols.
``paper`` (A_2)
    The split of the paper's Section 5: every Coriolis term goes on the column
    of a modal rate delta_j' it contains, the centrifugal terms (theta'^2) on the
    theta' column.

The emitted ``sdc(x, alpha)`` returns alpha A_1 + (1 - alpha) A_2, which is an
exact factorisation for every alpha because the identity is linear in N.
"""

from __future__ import annotations

import sympy as sp

from flmgen.derive.lagrange import Equations
from flmgen.errors import DerivationError

PARAMETERISATIONS = ("christoffel", "paper")


def _column_of_q(k: int) -> int:
    return 2 * k


def _column_of_qd(k: int) -> int:
    return 2 * k + 1


def christoffel_numerator(eqs: Equations) -> sp.Matrix:
    """N_1 with -K on the position columns and -C on the velocity columns."""
    nq = eqs.M.shape[0]
    N = sp.zeros(nq, 2 * nq)
    for k in range(nq):
        for r in range(nq):
            N[r, _column_of_q(k)] = -eqs.K[r, k]
            N[r, _column_of_qd(k)] = -eqs.C[r, k]
    return N


def paper_numerator(eqs: Equations) -> sp.Matrix:
    """N_2: each monomial of -h on the first of (delta_1', ..., delta_N', theta') it contains."""
    nq = eqs.M.shape[0]
    qd = eqs.syms.qd
    order = list(range(1, nq)) + [0]
    N = sp.zeros(nq, 2 * nq)
    for r in range(nq):
        for k in range(nq):
            N[r, _column_of_q(k)] = -eqs.K[r, k]
        for term in sp.Add.make_args(sp.expand(-eqs.h[r])):
            if term == 0:
                continue
            for k in order:
                if term.has(qd[k]) and sp.degree(term, qd[k]) >= 1:
                    N[r, _column_of_qd(k)] += sp.expand(term / qd[k])
                    break
            else:
                raise DerivationError(f"Coriolis term {term} of row {r} contains no velocity")
    return N


def prove_numerator(eqs: Equations, N: sp.Matrix, name: str) -> None:
    """Prove N(x) x == -h - K q by expansion; raise DerivationError otherwise."""
    x = sp.Matrix(eqs.syms.x)
    residual = (N * x + eqs.h + eqs.K * sp.Matrix(eqs.syms.q)).applyfunc(sp.expand)
    bad = [i for i, e in enumerate(residual) if e != 0]
    if bad:
        raise DerivationError(
            f"SDC parameterisation '{name}' is not exact: rows {bad} leave {residual[bad[0]]}")


def numerators(eqs: Equations) -> dict[str, sp.Matrix]:
    """Both SDC numerators, each proven exact."""
    out = {"christoffel": christoffel_numerator(eqs), "paper": paper_numerator(eqs)}
    for name, N in out.items():
        prove_numerator(eqs, N, name)
    return out
