"""The paper's printed model, eq. (10) AS PRINTED, as a model module (preset ``paper``).

This module follows the model-module contract (:mod:`flmgen.model.contract`) and imports only
numpy, so ``flmgen.load_model("paper")`` treats it like ``generated/flm2``. Its
numbers are copied from the transcription ``flmgen/paper/printed.toml`` (a
test checks that they agree and that :data:`SOURCE_HASH` is that file's
SHA-256); nothing is corrected:

* ``M(q)``: eq. (10)'s M with ``m11 = 0.04 + 0.162 d1^2 + 0.168 d2^2 + 0.318 d1 d2``
  and the constant elements -0.078, -0.072, 0.162, 0.159, 0.168.
* ``C xdot``: row 1 ``theta_dot * (0.324 d1 d1_dot + 0.336 d2 d2_dot + 0.318 d2 d1_dot)``
  (no ``d1 d2_dot`` term, as printed); rows 2, 3 ``-theta_dot^2 (Q d)`` with
  ``Q = [[0.162, 0.159], [0.159, 0.168]]`` **plus the printed velocity-free terms
  747.72 d2 (row 2) and 747.72 d1 (row 3)**.
* ``K = diag(0, 247.72, 3040.92)``.

Interpretation choices (documented, none changes eq. 10):

* The velocity-free 747.72 terms of the printed ``C xdot`` are stiffness terms.
  :func:`coriolis_vector` returns only the velocity-dependent part ``h`` and
  :func:`stiffness` returns ``K`` with the 747.72 terms folded in
  (``K[1,2] = K[2,1] = 747.72``), so that ``coriolis_matrix(x) @ qdot == h`` holds
  and ``M qddot = U - h - K q`` is eq. (10) exactly. :data:`NATURAL_FREQUENCIES_HZ`
  are those of ``M(0)`` and this ``K`` (= the linearisation :func:`linearize`).
* ``alpha`` in :func:`sdc`: the hub term ``h1 = theta_dot * b(d, d_dot)`` with
  ``b = d^T P d_dot``, ``P = [[0.324, 0], [0.318, 0.336]]`` is split as
  ``(alpha/2) b`` on the ``theta_dot`` column plus ``(1 - alpha/2) theta_dot (P^T d)_j``
  on the ``d_j_dot`` columns. ``alpha = 0`` is Section 5's split (everything on the
  d_dot columns: its f5, f8); ``alpha = 1`` is the even split, which is the
  Christoffel factorisation whenever ``C xdot`` is the Christoffel one (for the
  printed C it is not: the printed row 1 lacks ``0.318 d1 d2_dot theta_dot``). Rows
  2 and 3 (``theta_dot^2`` terms) always go on the ``theta_dot`` column, the
  747.72 and K terms on the d columns. ``A x + B u == f(x, u)`` for every alpha.
* :func:`output` is the printed normalised output ``y = theta - 2.63 d1 - 3.69 d2``
  (eq. 9 form); it implies ``v(L)/L = -2.63 d1 - 3.69 d2``, so
  :func:`tip_deflection` returns ``v(L) = L (-2.63 d1 - 3.69 d2)`` with Table 1's
  ``L = 0.9 m``. (The printed mode shapes thus have ``phi_i(L) < 0``, unlike the
  contract's ``phi_i(L) > 0``; the normalisation of the printed shapes is unknown.)
* theta (x[0]) does not enter f, g or sdc.

State ``x = [theta, theta_dot, d1, d1_dot, d2, d2_dot]`` (rad, rad/s, m, m/s);
``q = [theta, d1, d2]``; ``u`` (1,) = the hub torque (N m; a Python number is accepted). Every
function takes one state ``(6,)`` or a batch ``(6, K)`` (outputs get the trailing K axis); the shapes
are those of every model (one link, one input): ``g`` and ``B`` (6, 1), ``output`` and
``tip_deflection`` (1,). The printed model has no Jacobians: :func:`linearize` is at the origin only.
"""

import numpy as np

N_MODES = 2
N_STATES = 6
N_COORDS = 3
STATE_NAMES = ("theta", "theta_dot", "delta1", "delta1_dot", "delta2", "delta2_dot")
STATE_UNITS = ("rad", "rad/s", "m", "m/s", "m", "m/s")
N_LINKS = 1
N_INPUTS = 1
MODES_PER_LINK = (2,)
INPUT_NAMES = ("tau",)
#: Rows of :func:`linearize`'s C: the hub angle, the output y, the tip deflection, the tip position.
OUTPUT_NAMES = ("theta", "y", "tip_deflection", "tip_x", "tip_y")
JOINT_STATES = (0,)
LINK_MODE_STATES = ((2, 4),)
#: Table 1 (SI).
TABLE1 = {
    "length": 0.9,
    "width": 0.0032,
    "height": 0.019,
    "youngs_modulus": 71e9,
    "density": 2710.0,
    "second_moment": 5.253e-11,
    "hub_inertia": 5.8598e-4,
}
PARAMS = {"links": ({**TABLE1, "modes": 2},)}
#: SHA-256 of flmgen/paper/printed.toml (checked by tests/test_paper_model.py).
SOURCE_HASH = "5dbbbd13bd6805b524eaebe721cc5044928bb1f348fb6118c7a567a010c56c6e"
MODE_FAMILY = "paper-printed"

# --- eq. (10) as printed ------------------------------------------------------
#: m11 = M11_0 + M11_D11 d1^2 + M11_D22 d2^2 + M11_D12 d1 d2
M11_0, M11_D11, M11_D22, M11_D12 = 0.04, 0.162, 0.168, 0.318
#: the constant elements of M (rows/cols in q = [theta, d1, d2])
M_CONST = np.array([[0.0, -0.078, -0.072], [-0.078, 0.162, 0.159], [-0.072, 0.159, 0.168]])
#: C xdot row 1 = theta_dot * d^T P d_dot
P_HUB = np.array([[0.324, 0.0], [0.318, 0.336]])
#: C xdot rows 2, 3 = -theta_dot^2 * (Q d) + (velocity-free part)
Q_CENT = np.array([[0.162, 0.159], [0.159, 0.168]])
#: velocity-free terms of C xdot rows 2, 3: [[coef of d1, coef of d2], ...]
C_STIFF = np.array([[0.0, 747.72], [747.72, 0.0]])
#: eq. (10) K (printed diagonal)
K_PRINTED = np.diag([0.0, 247.72, 3040.92])
#: normalised output y = theta + Y_COEF . d
Y_COEF = np.array([-2.63, -3.69])

_K = K_PRINTED.copy()
_K[1:, 1:] += C_STIFF

# M = [[m11(d), b_r^T], [b_c, D]] with b_r, b_c, D constant. With the Schur
# complement s(d) = m11(d) - b_r^T D^-1 b_c (= det M / det D):
#   M(d)^-1 = Z + U W^T / s(d),  Z = [[0, 0], [0, D^-1]],  U = [1, -D^-1 b_c],  W = [1, -D^-1 b_r]
# (no LAPACK call per state).
_D_INV = np.linalg.inv(M_CONST[1:, 1:])
_Z = np.zeros((3, 3))
_Z[1:, 1:] = _D_INV
_U = np.concatenate(([1.0], -_D_INV @ M_CONST[1:, 0]))
_W = np.concatenate(([1.0], -M_CONST[0, 1:] @ _D_INV))
_SCHUR_0 = M11_0 - float(M_CONST[0, 1:] @ _D_INV @ M_CONST[1:, 0])
for _a in (M_CONST, P_HUB, Q_CENT, C_STIFF, K_PRINTED, Y_COEF, _Z, _U, _W, _K):
    _a.setflags(write=False)
del _a
# python floats for the single-state fast paths
_P00, _P01, _P10, _P11 = (float(v) for v in P_HUB.ravel())
_Q00, _Q01, _Q10, _Q11 = (float(v) for v in Q_CENT.ravel())
_K11, _K12, _K21, _K22 = (float(v) for v in _K[1:, 1:].ravel())


def _batch(x, sizes=(N_STATES,)):
    x = np.asarray(x, dtype=float)
    if x.ndim not in (1, 2) or x.shape[0] not in sizes:
        raise ValueError(f"expected shape (n,) or (n, K) with n in {sizes}, got {x.shape}")
    single = x.ndim == 1
    return (x[:, None] if single else x), single


def _schur(d1, d2):
    return _SCHUR_0 + M11_D11 * d1 * d1 + M11_D22 * d2 * d2 + M11_D12 * d1 * d2


def _solve(d1, d2, r):
    """Solve M(d) z = r for r of shape (3, ..., K) (K states along the last axis)."""
    w = (_W[0] * r[0] + _W[1] * r[1] + _W[2] * r[2]) / _schur(d1, d2)
    return np.tensordot(_Z, r, axes=1) + _U.reshape((3,) + (1,) * (r.ndim - 1)) * w


def mass_matrix(q):
    """Inertia matrix M(q) of eq. (10) as printed.

    Parameters
    ----------
    q : array (3,) or (3, K)
        ``[theta, d1, d2]`` (rad, m, m); a full state (6,) / (6, K) is also accepted.

    Returns
    -------
    array (3, 3) or (3, 3, K), kg m^2 / kg m / kg.
    """
    q, single = _batch(q, (N_MODES + 1, N_STATES))
    d1, d2 = (q[2], q[4]) if q.shape[0] == N_STATES else (q[1], q[2])
    m = np.repeat(M_CONST[:, :, None], q.shape[1], axis=2)
    m[0, 0] = M11_0 + M11_D11 * d1 * d1 + M11_D22 * d2 * d2 + M11_D12 * d1 * d2
    return m[..., 0] if single else m


def stiffness():
    """K of eq. (10) with the printed C xdot's velocity-free 747.72 terms folded in, (3, 3), N/m."""
    return _K.copy()


def _hub_form(d1, d2, dd1, dd2):
    """b(d, d_dot) = d^T P d_dot (C xdot row 1 over theta_dot)."""
    return d1 * (P_HUB[0, 0] * dd1 + P_HUB[0, 1] * dd2) + d2 * (P_HUB[1, 0] * dd1 + P_HUB[1, 1] * dd2)


def coriolis_vector(x):
    """Velocity-dependent part h of eq. (10)'s printed C xdot, (3,) or (3, K) (N m, N)."""
    x, single = _batch(x)
    td, d1, dd1, d2, dd2 = x[1], x[2], x[3], x[4], x[5]
    t2 = td * td
    h = np.stack((
        td * _hub_form(d1, d2, dd1, dd2),
        -t2 * (Q_CENT[0, 0] * d1 + Q_CENT[0, 1] * d2),
        -t2 * (Q_CENT[1, 0] * d1 + Q_CENT[1, 1] * d2),
    ))
    return h[:, 0] if single else h


def coriolis_matrix(x):
    """C(x) with ``C qdot = h`` (the alpha = 1 split of :func:`sdc`), (3, 3) or (3, 3, K)."""
    x, single = _batch(x)
    td, d1, dd1, d2, dd2 = x[1], x[2], x[3], x[4], x[5]
    c = np.zeros((3, 3, x.shape[1]))
    c[0, 0] = 0.5 * _hub_form(d1, d2, dd1, dd2)
    c[0, 1] = 0.5 * td * (P_HUB[0, 0] * d1 + P_HUB[1, 0] * d2)
    c[0, 2] = 0.5 * td * (P_HUB[0, 1] * d1 + P_HUB[1, 1] * d2)
    c[1, 0] = -td * (Q_CENT[0, 0] * d1 + Q_CENT[0, 1] * d2)
    c[2, 0] = -td * (Q_CENT[1, 0] * d1 + Q_CENT[1, 1] * d2)
    return c[..., 0] if single else c


def _sdc_one(x, alpha):
    th, td, d1, dd1, d2, dd2 = x.tolist()
    w = -(1.0 - 0.5 * alpha) * td
    f_ = np.array([
        [0.0, -0.5 * alpha * (d1 * (_P00 * dd1 + _P01 * dd2) + d2 * (_P10 * dd1 + _P11 * dd2)), 0.0,
         w * (_P00 * d1 + _P10 * d2), 0.0, w * (_P01 * d1 + _P11 * d2), 1.0],
        [0.0, td * (_Q00 * d1 + _Q01 * d2), -_K11, 0.0, -_K12, 0.0, 0.0],
        [0.0, td * (_Q10 * d1 + _Q11 * d2), -_K21, 0.0, -_K22, 0.0, 0.0],
    ])
    sol = _Z @ f_ + np.outer(_U, (_W @ f_) / _schur(d1, d2))
    a = np.zeros((N_STATES, N_STATES))
    a[0, 1] = a[2, 3] = a[4, 5] = 1.0
    a[1::2] = sol[:, :N_STATES]
    b = np.zeros((N_STATES, 1))
    b[1::2, 0] = sol[:, N_STATES]
    return a, b


def sdc(x, alpha=1.0):
    """SDC pair (A(x), B(x)) of eq. (14) with ``A x + B u == f(x, u)``.

    Parameters
    ----------
    x : array (6,) or (6, K)
    alpha : float
        Split of the hub Coriolis term (module docstring): 0 = Section 5's split,
        1 = the even (Christoffel-form) split.

    Returns
    -------
    A : array (6, 6) or (6, 6, K), 1/s and 1/s^2 entries
    B : array (6, 1) or (6, 1, K)
    """
    x, single = _batch(x)
    alpha = float(alpha)
    if single:
        return _sdc_one(x[:, 0], alpha)
    td, d1, dd1, d2, dd2 = x[1], x[2], x[3], x[4], x[5]
    k = x.shape[1]
    # F (3, 7, K): eq. (10)'s right side U - h - K q = F [x; u]
    f_ = np.zeros((3, N_STATES + 1, k))
    w = -(1.0 - 0.5 * alpha) * td
    f_[0, 1] = -0.5 * alpha * _hub_form(d1, d2, dd1, dd2)
    f_[0, 3] = w * (P_HUB[0, 0] * d1 + P_HUB[1, 0] * d2)
    f_[0, 5] = w * (P_HUB[0, 1] * d1 + P_HUB[1, 1] * d2)
    f_[1, 1] = td * (Q_CENT[0, 0] * d1 + Q_CENT[0, 1] * d2)
    f_[2, 1] = td * (Q_CENT[1, 0] * d1 + Q_CENT[1, 1] * d2)
    f_[1:, 2] = -_K[1:, 1, None]
    f_[1:, 4] = -_K[1:, 2, None]
    f_[0, N_STATES] = 1.0
    sol = _solve(d1, d2, f_)
    a = np.zeros((N_STATES, N_STATES, k))
    a[0, 1] = a[2, 3] = a[4, 5] = 1.0
    a[1::2] = sol[:, :N_STATES]
    b = np.zeros((N_STATES, 1, k))
    b[1::2, 0] = sol[:, N_STATES]
    return a, b


def _f_one(x, u):
    th, td, d1, dd1, d2, dd2 = x.tolist()
    t2 = td * td
    r0 = u - td * (d1 * (_P00 * dd1 + _P01 * dd2) + d2 * (_P10 * dd1 + _P11 * dd2))
    r1 = t2 * (_Q00 * d1 + _Q01 * d2) - _K11 * d1 - _K12 * d2
    r2 = t2 * (_Q10 * d1 + _Q11 * d2) - _K21 * d1 - _K22 * d2
    z = _Z @ (r0, r1, r2) + _U * ((_W[0] * r0 + _W[1] * r1 + _W[2] * r2) / _schur(d1, d2))
    return np.array((td, z[0], dd1, z[1], dd2, z[2]))


def _torque(u):
    """The hub torque of *u* (None, a number, (1,) or (1, K)): a number or (K,)."""
    if u is None:
        return 0.0
    u = np.asarray(u, dtype=float)
    if u.ndim == 0:
        return float(u)
    if u.ndim > 2 or u.shape[0] != N_INPUTS:
        raise ValueError(f"u must have shape ({N_INPUTS},) or ({N_INPUTS}, K), got {u.shape}")
    return float(u[0]) if u.ndim == 1 else u[0]


def f(x, u=None):
    """State derivative f(x) + g(x) u of eq. (11) from eq. (10), (6,) or (6, K)."""
    x = np.asarray(x, dtype=float)
    u = _torque(u)
    if x.shape == (N_STATES,) and np.ndim(u) == 0:
        return _f_one(x, float(u))
    x, single = _batch(x)
    rhs = -coriolis_vector(x) - _K @ x[0::2]
    rhs[0] += np.asarray(u, dtype=float)
    out = np.empty_like(x)
    out[0::2] = x[1::2]
    out[1::2] = _solve(x[2], x[4], rhs)
    return out[:, 0] if single else out


def g(x):
    """Input matrix g(x) = [0, (M^-1 e1)_1, 0, (M^-1 e1)_2, 0, (M^-1 e1)_3]^T, (6, 1) or (6, 1, K)."""
    x, single = _batch(x)
    e1 = np.zeros((3, x.shape[1]))
    e1[0] = 1.0
    out = np.zeros_like(x)
    out[1::2] = _solve(x[2], x[4], e1)
    return out[:, None, 0] if single else out[:, None]


def output(x):
    """Printed normalised output y = theta - 2.63 d1 - 3.69 d2 (after eq. 10; rad), (1,) or (1, K)."""
    x = np.asarray(x, dtype=float)
    return (x[0] + Y_COEF[0] * x[2] + Y_COEF[1] * x[4])[None]


def tip_deflection(x):
    """Tip deflection v(L) = L (-2.63 d1 - 3.69 d2) implied by the printed output (m), (1,) or (1, K)."""
    x = np.asarray(x, dtype=float)
    return (TABLE1["length"] * (Y_COEF[0] * x[2] + Y_COEF[1] * x[4]))[None]


def tip_position(x):
    """Tip position ``Rot(theta) [L, v(L)]`` (m), (2,) or (2, K)."""
    x = np.asarray(x, dtype=float)
    v = tip_deflection(x)[0]
    c, s = np.cos(x[0]), np.sin(x[0])
    return np.stack((TABLE1["length"] * c - v * s, TABLE1["length"] * s + v * c))


def energy(x):
    """T + V = 1/2 qdot^T M qdot + 1/2 q^T K q (J) with K of :func:`stiffness`, () or (K,).

    The printed C xdot is not the Christoffel one, so this is not conserved by
    the unforced printed dynamics (dE/dt = theta_dot^2 * 0.318 d1 d2_dot).
    """
    x, single = _batch(x)
    qd, q = x[1::2], x[0::2]
    t = 0.5 * np.einsum("ik,ijk,jk->k", qd, mass_matrix(x), qd)
    v = 0.5 * np.einsum("ik,ij,jk->k", q, _K, q)
    e = t + v
    return e[0] if single else e


def linearize(x0=None, u0=None):
    """``(A0 (6, 6), B0 (6, 1), C (5, 6), D (5, 1))`` at the origin, the rows of C and D
    :data:`OUTPUT_NAMES`; the printed model has no Jacobians elsewhere (ValueError)."""
    if x0 is not None or not (u0 is None or np.all(np.asarray(u0) == 0.0)):
        raise ValueError("the paper's printed model linearises only at the origin")
    a, b = sdc(np.zeros(N_STATES))
    c = np.zeros((len(OUTPUT_NAMES), N_STATES))
    y = np.array([1.0, 0.0, Y_COEF[0], 0.0, Y_COEF[1], 0.0])
    tip = TABLE1["length"] * np.array([0.0, 0.0, Y_COEF[0], 0.0, Y_COEF[1], 0.0])
    c[0, 0] = 1.0
    c[1] = y
    c[2] = tip
    c[4] = tip
    c[4, 0] = TABLE1["length"]
    return a, b, c, np.zeros((len(OUTPUT_NAMES), N_INPUTS))


def equilibrium(theta_ref):
    """``(x_eq, u_eq)`` at the hub angle *theta_ref* (rad, a number or (1,)): the printed model has no
    gravity, so ``x_eq = [theta_ref, 0, ...]`` and ``u_eq = [0]``."""
    x_eq = np.zeros(N_STATES)
    x_eq[0] = float(np.asarray(theta_ref, dtype=float).reshape(-1)[0])
    return x_eq, np.zeros(N_INPUTS)


def sdc_about(x, x_eq, alpha=1.0):
    """:func:`sdc` (theta enters nothing: the error dynamics about any ``x_eq`` have the same factors)."""
    if np.shape(x_eq) != (N_STATES,):
        raise ValueError(f"x_eq must have shape ({N_STATES},), got {np.shape(x_eq)}")
    return sdc(x, alpha)


def _frequencies():
    m0 = mass_matrix(np.zeros(3))
    w2 = np.linalg.eigvals(np.linalg.solve(m0[1:, 1:] - np.outer(m0[1:, 0], m0[0, 1:]) / m0[0, 0], _K[1:, 1:]))
    return tuple(float(v) for v in np.sort(np.sqrt(np.abs(w2.real)) / (2.0 * np.pi)))


#: Flexible-mode frequencies (Hz) of M(0) and K (:func:`stiffness`), i.e. of :func:`linearize`.
NATURAL_FREQUENCIES_HZ = _frequencies()
