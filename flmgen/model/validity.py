"""The model's validity region, as the runtime checks it.

An assumed-modes model is an expansion for small elastic deflections: each link's
deflection ``v_i(s) = sum_k phi_ik(s) delta_ik`` is measured in the link frame and its
kinetic energy is exact only for the kinematics it was derived with. Two checks
follow.

* **Hard limit.** Where the mass matrix M(q) is not positive definite the equations
  of motion do not hold at all; every factorisation of M(q) detects that (NumPy,
  C, the embedded step, the compiled loop, the FMU) and a run stops with
  :class:`flmgen.errors.ModelValidityError`.
* **Soft limit.** Beyond a tip deflection of about a tenth of the link length
  (:data:`DEFLECTION_WARN_RATIO`) small-deflection beam theory, and with it the
  model, is approximate: a run warns once (:func:`first_large_deflection`).
"""

from __future__ import annotations

import numpy as np

#: ``|v_i(L_i)| / L_i`` above which a run warns that the small-deflection model is approximate
DEFLECTION_WARN_RATIO = 0.1


def deflection_ratio(model, x: np.ndarray) -> np.ndarray:
    """``max_i |v_i(L_i)| / L_i`` for states *x* (n_states,) or rows (K, n_states); (K,) or a float."""
    x = np.asarray(x, dtype=float)
    rows = np.atleast_2d(x)
    tips = np.asarray(model.tip_deflection(rows.T), dtype=float).reshape(-1, rows.shape[0])
    ratio = np.abs(tips / np.array(model.layout.link_lengths)[:, None]).max(axis=0)
    return float(ratio[0]) if x.ndim == 1 else ratio


def first_large_deflection(model, t: np.ndarray, x: np.ndarray,
                           limit: float = DEFLECTION_WARN_RATIO) -> tuple[float, float] | None:
    """``(t, ratio)`` of the first recorded row whose :func:`deflection_ratio` exceeds *limit*, and the
    largest ratio of the run; None when no row does (or the model has no flexible link).

    Parameters
    ----------
    t : ndarray (K,)
        Recorded times, s.
    x : ndarray (K, n_states)
        Recorded states.
    """
    if model.n_modes == 0 or len(t) == 0:
        return None
    ratio = deflection_ratio(model, x)
    over = np.flatnonzero(ratio > limit)
    if over.size == 0:
        return None
    return float(t[over[0]]), float(ratio.max())


def large_deflection_warning(case: str, t_first: float, peak: float) -> str:
    """The one-line warning a run prints when its tip deflection left the small-deflection range."""
    return (f"case {case}: the tip deflection exceeds {DEFLECTION_WARN_RATIO:g} of the link length from t = "
            f"{t_first:.4g} s (peak |v(L)|/L = {peak:.3g}); the assumed-modes model is a small-deflection model, "
            "so the results beyond it are approximate")


def validity_message(t: float, exc: Exception) -> str:
    """``the state left the model's validity region at t = ... s (cause)``: the one wording of that stop
    (the loops' and the prescribed runs')."""
    return f"the state left the model's validity region at t = {t:.4g} s ({exc})"
