"""Fast certified CARE solver (``flmgen/csrc/care.c``) called through ctypes.

Solves the controller Riccati equation of the SDRE (paper, eq. for P(x) in
Section 3)

.. math:: A^T P + P A - P B R^{-1} B^T P + Q = 0

for the stabilising :math:`P = P^T \\ge 0`, and the dual filter equation of the
SDRE Kalman filter (Section 4) :math:`A P + P A^T - P H^T R^{-1} H P + Q = 0`.
The C library is compiled on first use with :mod:`flmgen.model.cbuild` (cached).

The solver balances the problem (exact power-of-two symplectic scaling),
warm-starts Newton-Kleinman from ``P0`` (typically the previous SDRE step),
certifies the result (P > 0 and -(Acl^T P + P Acl) > 0 prove the closed loop
Hurwitz), and falls back to a matrix-sign-function cold start when the warm
start does not stabilise. It never returns NaN: on failure ``P`` is ``None``
and the status says why. Every model ``flmgen derive`` can produce fits
(:data:`NMAX` = 64 states: a chain of up to 32 coordinates).

Per call, :meth:`CareSolver.solve` (and :func:`solve_care`) hand float64,
C-contiguous arrays of valid shapes straight to C through a small CPython
extension (``csrc/care_ext.c``, built in the same cache as the library);
other inputs (lists, other dtypes, non-contiguous arrays, wrong shapes) go
through :func:`_check_shapes` first, so the checks are the same on both paths.
Without a compiler for the extension (no Python headers) ctypes is used.

Interface
    :func:`solve_care` ``(A, B, Q, R, P0=None) -> (P, status)`` for 1 <= m <= n <= :data:`NMAX`;
    :func:`solve_filter_are` ``(A, H, Q, R)`` the Kalman-filter dual; :func:`solve_care_sequence` a
    whole sequence in C, each solve warm-started from the linear predictor ``2 P_{k-1} - P_{k-2}``;
    :class:`CareSolver` keeps one workspace per equation. The C code (``flmgen/csrc/care.[ch]``,
    C99) has no malloc and no mutable globals; every generated model carries a private, prefixed
    copy of it (``NAME_care.[ch]``). Complex inputs are a :class:`~flmgen.errors.ParameterError`.

Method
    * Symplectic balancing of the Hamiltonian by powers of two (exact), as scipy does, so stiff
      beams with kHz modes solve wherever scipy does; :attr:`CareStatus.OK` needs the relative
      residual <= 1e-10 in both the balanced and the original coordinates.
    * Warm-started Newton-Kleinman; each step's Lyapunov equation is solved by Bartels-Stewart on
      the real Schur form of the balanced closed loop (Hessenberg + Francis QR in C, O(n^3)), which
      is kept and reused across steps while the iteration contracts.
    * Every result is certified: P > 0 and -(Acl^T P + P Acl) > 0 (Cholesky) prove the closed loop
      Hurwitz by Lyapunov's theorem. A warm start that does not stabilise is rejected and the
      matrix-sign-function cold start (determinant scaling) is used, then Newton polish and the
      same certificate. Iterations are capped; the status (:class:`CareStatus`) says why a solve
      failed, and ``P`` is then ``None``.

Coverage and cost
    ``tests/flmgen/control/test_care_coverage.py`` runs the solver against scipy at the first step
    and along a seeded trajectory, for the controller and both filter cases, on five beams (Table 1,
    a stiff steel beam with modes up to 3.9 kHz, a soft beam, a light and a heavy hub) and N = 1..12
    modes: wherever scipy's answer is valid, the fast solver returns OK with a residual no worse
    than max(1e-9, 2x scipy's); ``test_care_schur.py`` checks the Schur-based Lyapunov solver and
    the CARE against scipy for n = 2..64. ``bench/bench_riccati.py`` measures the warm solve per
    call against scipy's at n = 6..64.
"""

from __future__ import annotations

import ctypes
import sys
import threading
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import numpy as np

from flmgen.control.care_residual import care_residual
from flmgen.errors import CompilerError, ParameterError, RiccatiError
from flmgen.model.cbuild import build_shared

__all__ = [
    "CareStatus",
    "CareMethod",
    "CareInfo",
    "CareSolver",
    "NMAX",
    "solve_care",
    "solve_filter_are",
    "solve_care_sequence",
    "relative_residual",
    "library_path",
]

CSRC = Path(__file__).resolve().parents[1] / "csrc"
#: largest state dimension of the compiled solver (CARE_NMAX of care.h)
NMAX = 64
_FLAGS = ("-std=c99", "-O3", f"-DCARE_NMAX={NMAX}")


class CareStatus(IntEnum):
    """Status codes of ``care_solve`` (``enum care_status`` in care.h)."""

    OK = 0  #: converged, certified stabilising, relative residual <= 1e-10
    BAD_SIZE = 1  #: n or m out of range (raised as ParameterError here)
    NAN_INPUT = 2  #: non-finite entry in A, B, Q or R (raised as ParameterError)
    BAD_Q = 3  #: Q not symmetric positive semidefinite (raised as ParameterError)
    BAD_R = 4  #: R not symmetric positive definite (raised as ParameterError)
    NOT_STABILISABLE = 5  #: no stabilising solution certified (unstabilisable, or hopelessly ill-conditioned)
    NO_CONVERGENCE = 6  #: iteration cap reached
    SINGULAR = 7  #: Hamiltonian (numerically) has imaginary-axis eigenvalues
    INACCURATE = 8  #: certified stabilising, residual > 1e-10 (P is returned)


class CareMethod(IntEnum):
    """How the solution was obtained (``enum care_method``)."""

    WARM = 0  #: warm start from P0 accepted
    COLD = 1  #: no P0: matrix-sign cold start + Newton polish
    FALLBACK = 2  #: P0 rejected (e.g. not stabilising), cold start used


@dataclass(frozen=True)
class CareInfo:
    """Diagnostics of one solve (``care_info``)."""

    status: CareStatus
    method: CareMethod
    warm_status: CareStatus  #: why the warm start was rejected (OK if it was not)
    iterations: int  #: Newton / chord steps
    factorizations: int  #: real Schur factorisations of a closed loop (the Lyapunov operator)
    sign_iterations: int  #: matrix-sign iterations
    residual: float  #: relative residual, see :func:`relative_residual`
    balanced_residual: float = float("nan")  #: the same measure in the solver's balanced coordinates

    @property
    def fallback(self) -> bool:
        """True if a warm start was given but rejected."""
        return self.method is CareMethod.FALLBACK


class _InfoC(ctypes.Structure):
    _fields_ = [
        ("status", ctypes.c_int),
        ("method", ctypes.c_int),
        ("warm_status", ctypes.c_int),
        ("iterations", ctypes.c_int),
        ("factorizations", ctypes.c_int),
        ("sign_iterations", ctypes.c_int),
        ("residual", ctypes.c_double),
        ("balanced_residual", ctypes.c_double),
    ]


#: numpy view of an array of care_info records
INFO_DTYPE = np.dtype([(name, np.int32 if ct is ctypes.c_int else np.float64)
                       for name, ct in _InfoC._fields_], align=True)

_INPUT_ERRORS = {
    CareStatus.BAD_SIZE: "matrix sizes out of range",
    CareStatus.NAN_INPUT: "A, B, Q and R must be finite (got NaN or inf)",
    CareStatus.BAD_Q: "Q must be symmetric positive semidefinite",
    CareStatus.BAD_R: "R must be symmetric positive definite",
}
_STATUS = tuple(CareStatus)
_METHOD = tuple(CareMethod)


def library_path() -> Path:
    """Build (or find in the cache) the solver library and return its path."""
    return build_shared([CSRC / "care.c"], "care", flags=_FLAGS,
                        symbols=("care_solve", "care_solve_packed", "care_solve_sequence", "care_workspace_bytes"))


class _Buffers:
    """Preallocated operands of care_solve_packed for one (n, m): one array, views into it."""

    def __init__(self, n: int, m: int) -> None:
        sizes = [n * n, n * m, n * n, m * m, n * n, n * n]
        self.buf = np.zeros(sum(sizes))
        offs = np.cumsum([0] + sizes)
        A, B, Q, R, P0, P = (self.buf[a:b] for a, b in zip(offs[:-1], offs[1:]))
        self.A, self.B, self.Q, self.P0, self.P = (
            A.reshape(n, n), B.reshape(n, m), Q.reshape(n, n), P0.reshape(n, n), P.reshape(n, n))
        self.B1 = B  # (n,) view, for m == 1
        self.R = R.reshape(m, m)
        self.addr = self.buf.ctypes.data


class _Library:
    """The compiled solver, loaded once per process, argtypes set once."""

    def __init__(self) -> None:
        lib = ctypes.CDLL(str(library_path()))
        vp, ci = ctypes.c_void_p, ctypes.c_int
        lib.care_solve.argtypes = [ci, ci, vp, vp, vp, vp, vp, vp, vp, vp]
        lib.care_solve.restype = ci
        lib.care_solve_sequence.argtypes = [ci, ci, ci, vp, ci, vp, ci, vp, ci, vp, ci,
                                            vp, vp, vp, vp]
        lib.care_solve_sequence.restype = ci
        lib.care_solve_packed.argtypes = [ci, ci, ci, vp, vp, vp]
        lib.care_solve_packed.restype = ci
        lib.care_workspace_init.argtypes = [vp]
        lib.care_workspace_init.restype = None
        lib.care_workspace_bytes.restype = ctypes.c_size_t
        lib.care_info_bytes.restype = ctypes.c_size_t
        lib.care_status_name.argtypes = [ci]
        lib.care_status_name.restype = ctypes.c_char_p
        if lib.care_nmax() != NMAX or lib.care_info_bytes() != ctypes.sizeof(_InfoC) \
                or INFO_DTYPE.itemsize != ctypes.sizeof(_InfoC):
            raise RiccatiError("care library does not match flmgen.control.riccati (stale build?)")
        self.lib = lib
        self.ws_bytes = lib.care_workspace_bytes()


_LIB: _Library | None = None
_LIB_LOCK = threading.Lock()
_EXT: object = None  # the loaded extension module, False if unavailable, None = not tried
_EXT_LOCK = threading.Lock()


def extension_path() -> Path:
    """Build (or find in the cache) the CPython extension of the per-call path; return its path.

    ``flmgen/csrc/care_ext.c`` compiled against this interpreter's and NumPy's
    headers (both enter the cache key through the flags).

    Raises
    ------
    CompilerError
        No compiler, no Python headers, or a failed compilation.
    """
    import sysconfig

    include = sysconfig.get_paths().get("include")
    if not include or not (Path(include) / "Python.h").is_file():
        raise CompilerError(f"Python.h not found (include dir {include!r}); install the Python headers")
    import hashlib

    # care.c is #included, not compiled as a source: key the cache on its content
    care_c = hashlib.sha256((CSRC / "care.c").read_bytes()).hexdigest()[:16]
    flags = [*_FLAGS, "-fno-strict-aliasing", f"-DFLMGEN_CARE_C={care_c}",
             f"-DFLMGEN_PYTAG={sys.implementation.cache_tag}_{np.__version__}"]
    libs = ["-lm"] + (["-undefined", "dynamic_lookup"] if sys.platform == "darwin" else [])
    return build_shared([CSRC / "care_ext.c"], "care_ext", flags=flags,
                        include_dirs=[include, np.get_include()], libs=libs)


def _extension():
    """The compiled extension module, or None when it cannot be built or loaded (ctypes is used)."""
    global _EXT
    if _EXT is None:
        with _EXT_LOCK:
            if _EXT is None:
                _EXT = _load_extension()
    return _EXT or None


def _load_extension():
    import importlib.machinery
    import importlib.util

    try:
        path = str(extension_path())
        loader = importlib.machinery.ExtensionFileLoader("_care_ext", path)
        spec = importlib.util.spec_from_file_location("_care_ext", path, loader=loader)
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
    except (CompilerError, ImportError, OSError):
        return False
    if mod.nmax() != NMAX or mod.workspace_bytes() != _library().ws_bytes:
        return False
    return mod


def _library() -> _Library:
    global _LIB
    if _LIB is None:
        with _LIB_LOCK:
            if _LIB is None:
                _LIB = _Library()
    return _LIB


def _real_array(X, name: str) -> np.ndarray:
    """*X* as a float64 array; complex or non-numeric input is a ParameterError."""
    try:
        X = np.asarray(X)
        if np.iscomplexobj(X):
            raise ParameterError(
                f"CARE matrices must be real: {name} is complex (dtype {X.dtype}); "
                "this solver does not solve complex Riccati equations")
        return X.astype(float, copy=False)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ParameterError):
            raise
        raise ParameterError(f"CARE matrices must be real numeric arrays: {name}: {exc}") from exc


def _check_shapes(A, B, Q, R, P0):
    """The one place where shapes are validated; values are checked in C."""
    A, B, Q, R = (_real_array(X, name) for X, name in ((A, "A"), (B, "B"), (Q, "Q"), (R, "R")))
    if P0 is not None:
        P0 = _real_array(P0, "P0")
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ParameterError(f"A must be square (n, n), got shape {A.shape}")
    n = A.shape[0]
    if not 1 <= n <= NMAX:
        raise ParameterError(f"state dimension n={n} outside 1..{NMAX} (CARE_NMAX)")
    if B.ndim == 1 and B.shape[0] == n:
        m = 1
    elif B.ndim == 2 and B.shape[0] == n:
        m = B.shape[1]
    else:
        raise ParameterError(f"B must have shape ({n},) or ({n}, m), got {B.shape}")
    if not 1 <= m <= n:
        raise ParameterError(f"input dimension m={m} outside 1..n={n}")
    if Q.shape != (n, n):
        raise ParameterError(f"Q must have shape ({n}, {n}), got {Q.shape}")
    if m == 1 and R.size == 1:
        R = R.reshape(())
    elif R.shape != (m, m):
        raise ParameterError(f"R must have shape ({m}, {m}), got {R.shape}")
    if P0 is not None and P0.shape != (n, n):
        raise ParameterError(f"P0 must have shape ({n}, {n}), got {P0.shape}")
    return A, B, Q, R, P0, n, m


def _raise_for_input(status: int) -> None:
    if status in _INPUT_ERRORS:
        raise ParameterError(_INPUT_ERRORS[CareStatus(status)])


class CareSolver:
    """A CARE solver with its own C workspace and preallocated buffers.

    The workspace keeps the LU factorisation of the last Lyapunov operator,
    which later warm-started solves reuse; so give each Riccati equation that
    is solved repeatedly its own solver (e.g. one for the SDRE controller and
    one for the filter) -- alternating two equations on one workspace forces a
    refactorisation at every call. Thread-safe (calls are serialised).
    """

    def __init__(self) -> None:
        lib = _library()
        self._call = lib.lib.care_solve_packed
        self._ws = ctypes.create_string_buffer(lib.ws_bytes)
        self._ws_addr = ctypes.addressof(self._ws)
        lib.lib.care_workspace_init(self._ws_addr)
        self._info = _InfoC()
        self._info_addr = ctypes.addressof(self._info)
        self._bufs: dict[tuple[int, int], _Buffers] = {}
        self._lock = threading.Lock()
        ext = _extension()
        self._ext = ext.solve if ext is not None else None

    def _info_record(self) -> CareInfo:
        i = self._info
        return CareInfo(CareStatus(i.status), CareMethod(i.method), CareStatus(i.warm_status),
                        i.iterations, i.factorizations, i.sign_iterations, i.residual,
                        i.balanced_residual)

    def solve(self, A, B, Q, R, P0=None, *, return_info: bool = False):
        """:func:`solve_care` on this solver's workspace (same arguments and results)."""
        ext = self._ext
        if ext is None:
            return self._solve_ctypes(A, B, Q, R, P0, return_info)
        # fast path: float64 C-contiguous arrays of valid shapes go to C as they are;
        # anything else comes back NotImplemented and is validated/converted here
        with self._lock:
            out = ext(self._ws_addr, A, B, Q, R, P0, return_info)
        if out is NotImplemented:
            A, B, Q, R, P0, _, _ = _check_shapes(A, B, Q, R, P0)
            A, B, Q, R = (np.ascontiguousarray(X) for X in (A, B, Q, R))
            if P0 is not None:
                P0 = np.ascontiguousarray(P0)
            with self._lock:
                out = ext(self._ws_addr, A, B, Q, R, P0, return_info)
        st, P, info = out
        if st in _INPUT_ERRORS:
            _raise_for_input(st)
        if return_info:
            return P, _STATUS[st], CareInfo(_STATUS[info[0]], _METHOD[info[1]], _STATUS[info[2]],
                                            *info[3:])
        return P, _STATUS[st]

    def _solve_ctypes(self, A, B, Q, R, P0, return_info):
        A, B, Q, R, P0, n, m = _check_shapes(A, B, Q, R, P0)
        b = self._bufs.get((n, m))
        if b is None:
            b = self._bufs[(n, m)] = _Buffers(n, m)
        with self._lock:
            b.A[...] = A
            if B.ndim == 1:
                b.B1[...] = B
            else:
                b.B[...] = B
            b.Q[...] = Q
            b.R[...] = R
            if P0 is not None:
                b.P0[...] = P0
            st = self._call(n, m, P0 is not None, b.addr, self._ws_addr, self._info_addr)
            info = self._info_record() if return_info else None
            P = b.P.copy() if st == 0 or st == 8 else None
        if st in _INPUT_ERRORS:
            _raise_for_input(st)
        status = _STATUS[st]
        return (P, status, info) if return_info else (P, status)

    def solve_filter(self, A, H, Q, R, P0=None, *, return_info: bool = False):
        """:func:`solve_filter_are` on this solver's workspace."""
        H = _real_array(H, "H")
        return self.solve(_real_array(A, "A").T, H.T, Q, R, P0, return_info=return_info)

    def solve_sequence(self, A, B, Q, R, P0=None):
        """:func:`solve_care_sequence` on this solver's workspace."""
        A = np.ascontiguousarray(_real_array(A, "A"))
        if A.ndim != 3 or A.shape[1] != A.shape[2] or A.shape[0] < 1:
            raise ParameterError(f"A must have shape (K, n, n) with K >= 1, got {A.shape}")
        K = A.shape[0]
        B, Q, R = (_real_array(X, name) for X, name in ((B, "B"), (Q, "Q"), (R, "R")))
        per = {"B": B.ndim == 3, "Q": Q.ndim == 3, "R": R.ndim == 3}
        for name, X in (("B", B), ("Q", Q), ("R", R)):
            if per[name] and X.shape[0] != K:
                raise ParameterError(f"{name} has {X.shape[0]} problems, A has {K}")
        *_, n, m = _check_shapes(A[0], B[0] if per["B"] else B, Q[0] if per["Q"] else Q,
                                 R[0] if per["R"] else R, P0)
        Bc = np.ascontiguousarray(B.reshape((K, n, m) if per["B"] else (n, m)))
        Qc = np.ascontiguousarray(Q)
        Rc = np.ascontiguousarray(R.reshape((K, m, m) if per["R"] else (m, m)))
        p0 = None if P0 is None else np.ascontiguousarray(_real_array(P0, "P0"))
        P = np.zeros((K, n, n))
        info = np.zeros(K, dtype=INFO_DTYPE)
        with self._lock:
            _library().lib.care_solve_sequence(
                n, m, K, A.ctypes.data, n * n, Bc.ctypes.data, n * m * per["B"],
                Qc.ctypes.data, n * n * per["Q"], Rc.ctypes.data, m * m * per["R"],
                None if p0 is None else p0.ctypes.data, P.ctypes.data, self._ws_addr,
                info.ctypes.data)
        bad = np.isin(info["status"], list(_INPUT_ERRORS))
        if bad.any():
            k = int(np.argmax(bad))
            raise ParameterError(f"problem {k}: {_INPUT_ERRORS[CareStatus(int(info['status'][k]))]}")
        return P, info


_DEFAULT: CareSolver | None = None
_DEFAULT_LOCK = threading.Lock()


def _default() -> CareSolver:
    global _DEFAULT
    with _DEFAULT_LOCK:
        if _DEFAULT is None:
            _DEFAULT = CareSolver()
    return _DEFAULT


def solve_care(A, B, Q, R, P0=None, *, return_info: bool = False):
    """Stabilising solution of A^T P + P A - P B R^-1 B^T P + Q = 0.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix (e.g. the SDC matrix A(x) of the SDRE), 1 <= n <= NMAX.
    B : array_like, shape (n,) or (n, m)
        Input matrix, 1 <= m <= n.
    Q : array_like, shape (n, n)
        Symmetric positive semidefinite state weight.
    R : float or array_like, shape (m, m)
        Symmetric positive definite input weight (any single-element form for m = 1).
    P0 : array_like, shape (n, n), optional
        Warm start, typically the previous solution. A non-stabilising P0 is
        detected and a cold start is used instead (``info.method == FALLBACK``).
    return_info : bool
        Also return a :class:`CareInfo`.

    Returns
    -------
    P : ndarray, shape (n, n), or None
        The stabilising solution; ``None`` unless status is OK or INACCURATE.
    status : CareStatus
    info : CareInfo
        Only if *return_info*.

    Raises
    ------
    ParameterError
        Wrong shapes, sizes beyond :data:`NMAX`, complex or non-numeric input,
        non-finite entries, Q not symmetric PSD, R not SPD.
    """
    return (_DEFAULT or _default()).solve(A, B, Q, R, P0, return_info=return_info)


def solve_filter_are(A, H, Q, R, P0=None, *, return_info: bool = False):
    """Stabilising solution of the filter equation A P + P A^T - P H^T R^-1 H P + Q = 0.

    The dual of :func:`solve_care` with (A^T, H^T): H has shape (p, n) or (n,)
    for a single measurement; R (p, p) is the measurement noise covariance and
    Q (n, n) the process noise covariance of the SDRE Kalman filter (Section 4).
    Uses the module's default :class:`CareSolver`; give the filter its own
    :class:`CareSolver` when it alternates with a controller.
    """
    return (_DEFAULT or _default()).solve_filter(A, H, Q, R, P0, return_info=return_info)


def solve_care_sequence(A, B, Q, R, P0=None):
    """Solve a sequence of CAREs in C, each warm-started from the previous solutions.

    Problem k starts from the linear extrapolation 2 P_{k-1} - P_{k-2} of the
    two previous solutions (from P_{k-1}, or P0, at the start); every result is
    certified as in :func:`solve_care`. This is the benchmark's compiled path:
    no Python between the solves.

    Parameters
    ----------
    A : array_like, shape (K, n, n)
    B : array_like, shape (K, n, m), or (n,) / (n, m) shared by all problems
    Q : array_like, shape (K, n, n) or (n, n)
    R : float or array_like, shape (K, m, m) or (m, m)
    P0 : array_like, shape (n, n), optional
        Warm start of the first problem.

    Returns
    -------
    P : ndarray, shape (K, n, n)
        Solutions; entries of failed problems are zero (see *info*).
    info : ndarray of :data:`INFO_DTYPE`, shape (K,)
        Per-problem ``care_info`` records (fields status, method, ...).
    """
    return (_DEFAULT or _default()).solve_sequence(A, B, Q, R, P0)


def relative_residual(A, B, Q, R, P) -> float:
    """||A^T P + P A - P G P + Q||_F / (||Q||_F + 2||A^T P||_F + ||P G P||_F), G = B R^-1 B^T.

    The project's one definition of the CARE residual: the measure reported in
    :attr:`CareInfo.residual` (computed there in C, here in NumPy).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n,) or (n, m)
    Q : array_like, shape (n, n)
    R : float or array_like, shape (m, m)
    P : array_like, shape (n, n)

    Returns
    -------
    float
        Dimensionless; 0 for an exact solution.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    R = np.atleast_2d(np.asarray(R, dtype=float))
    return care_residual(A, B, np.asarray(Q, dtype=float), np.linalg.inv(R), np.asarray(P, dtype=float))[0]
