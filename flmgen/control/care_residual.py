"""The relative residual of a continuous algebraic Riccati equation (CARE), the project's one definition.

Used by the CARE policy (:mod:`flmgen.control.care_policy`) and the C solver's Python side
(:func:`flmgen.control.riccati.relative_residual`); NumPy only.
"""

from __future__ import annotations

import numpy as np


def care_residual(a: np.ndarray, b: np.ndarray, q: np.ndarray, r_inv: np.ndarray, p: np.ndarray):
    """``(residual, K, Ric)``: THE relative CARE residual of the project,

    ``||A^T P + P A - P G P + Q||_F / (||Q||_F + 2 ||A^T P||_F + ||P G P||_F)``,
    ``G = B R^-1 B^T`` (the C solver's ``care_info.residual``,
    :func:`flmgen.control.riccati.relative_residual`), with ``P G P`` formed as the
    rank-m product ``(P B) R^-1 (P B)^T`` (forming G first loses digits when
    cond(P) >> 1); also the gain ``K = R^-1 B^T P`` (m, n) and the residual
    matrix, computed once for all three.
    """
    atp = a.T @ p
    pb = p @ b
    kt = r_inv @ pb.T
    pgp = pb @ kt
    res = atp + atp.T - pgp + q
    scale = np.linalg.norm(q) + 2.0 * np.linalg.norm(atp) + np.linalg.norm(pgp)
    rel = float(np.linalg.norm(res) / scale) if scale > 0 else float(np.linalg.norm(res))
    return rel, kt, res
