"""The compiled backend: a generated model's C source behind the NumPy module's interface.

``flmgen.load_model(name, backend="c")`` compiles ``NAME.c`` (cached by a hash
of the sources, flags and compiler, see :mod:`flmgen.model.cbuild`), loads it with
ctypes and returns a module-like object: ``f``, ``sdc``, ``mass_matrix``,
``output``, ``tip_deflection`` and ``energy`` run in C; the constants and the
functions without a C version (``g``, ``stiffness``, ``coriolis_*``,
``mode_shapes``, ``deflection``) are bound explicitly from the NumPy module
beside it, as :mod:`flmgen.model.contract` lists them (no attribute forwarding).
Batches (N_STATES, K) are looped in Python over the trailing axis.

The C functions that solve with M(q) return a status (``NAME_MODEL_*`` of ``NAME.h``):
``MASS_NOT_PD`` becomes :class:`flmgen.errors.ModelValidityError` naming the state (and the
first failing column of a batch, and the failing pivot, recomputed in Python by
:func:`mass_pivot_failure` from ``NAME_mass_matrix``), with the message of the NumPy module;
``NAN_INPUT`` and ``NONFINITE_RESULT`` leave NaN in the outputs, as the NumPy module's
arithmetic would (a non-finite state is not tested).
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from flmgen.errors import ModelError, ModelValidityError
from flmgen.model.cbuild import build_shared
from flmgen.model.contract import C_EXTRAS, CONSTANTS, GENERATED_EXTRAS, MASS_PIVOT_RTOL
from flmgen.model.numpy_import import import_numpy_module

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)
#: ``NAME_MODEL_*`` of a generated C model (flmgen.derive.emit.render.MODEL_STATUS)
MODEL_OK, MODEL_MASS_NOT_PD, MODEL_NAN_INPUT, MODEL_NONFINITE_RESULT = 0, 1, 2, 3


def mass_pivot_failure(M: np.ndarray, rtol: float = MASS_PIVOT_RTOL) -> tuple[int, float, float] | None:
    """The first pivot of one mass matrix that fails the test of :data:`flmgen.model.contract.MASS_PIVOT_RTOL`.

    Parameters
    ----------
    M : ndarray (n, n)
        A mass matrix M(q) (SI).
    rtol : float
        The relative pivot tolerance.

    Returns
    -------
    (j, d_j, M_jj) or None
        The index j (in q) of the first Cholesky pivot ``d_j = M_jj - sum_{k<j} L_jk^2`` (before the
        square root, the loop of the generated C kernel) that is not finite or not above ``rtol M_jj``,
        with d_j and M_jj; None if M passes.
    """
    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d = d - L[j, k] * L[j, k]
        if not (d > rtol * M[j, j] and d < np.inf):
            return j, float(d), float(M[j, j])
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s = s - L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return None


def state_text(names, x) -> str:
    """``theta=0.1, theta_dot=...`` (6 significant digits) for a state *x* with the names *names*."""
    return ", ".join(f"{nm}={float(v):.6g}" for nm, v in zip(names, x))


def mass_cause(model, x, what: str = "") -> str | None:
    """Why M(q) fails at the state *x* of *model*, in the words of the generated NumPy module.

    Parameters
    ----------
    model : flmgen.model.loader.Model or a model module
        Provides ``mass_matrix`` and the state names (``state_names`` or ``STATE_NAMES``).
    x : ndarray (N_STATES,)
    what : str
        Words before the state, e.g. ``"the estimate "``.

    Returns
    -------
    str or None
        ``"the mass matrix M(q) is not positive definite at <what>theta=..., ...: pivot j (name) of its
        Cholesky factorisation is d, not above MASS_PIVOT_RTOL M[j, j] = ..."``; None when M(q) passes
        the test at *x* (or *x* is not finite).
    """
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        return None
    names = tuple(getattr(model, "state_names", None) or model.STATE_NAMES)
    module = getattr(model, "module", model)
    rtol = float(getattr(module, "MASS_PIVOT_RTOL", MASS_PIVOT_RTOL))
    with np.errstate(all="ignore"):
        bad = mass_pivot_failure(np.asarray(model.mass_matrix(x[0::2]), dtype=float), rtol)
    if bad is None:
        return None
    j, d, mjj = bad
    return (f"the mass matrix M(q) is not positive definite at {what}{state_text(names, x)}: pivot {j} "
            f"({names[2 * j]}) of its Cholesky factorisation is {d:.6g}, not above MASS_PIVOT_RTOL M[{j}, {j}] = "
            f"{rtol * mjj:.6g}")


def _validity_error(model, x, column: int | None) -> ModelValidityError:
    """The ModelValidityError of a C call that returned MODEL_MASS_NOT_PD at the state *x*."""
    where = "" if column is None else f" (column {column} of the batch)"
    cause = mass_cause(model, x)
    if cause is None:  # the Python pivots pass where C's failed: rounding at the threshold
        names = tuple(model.STATE_NAMES)
        cause = f"the mass matrix M(q) is not positive definite at {state_text(names, x)}"
    head, sep, tail = cause.partition(": pivot")
    exc = ModelValidityError(head + where + sep + tail, state=np.array(x, dtype=float))
    exc.column = column
    return exc


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_DOUBLE_P)


class CModule:
    """Module-like wrapper over a compiled generated model.

    Parameters
    ----------
    folder : Path
        Generated model folder holding NAME.c, NAME.h and NAME.py.
    name : str
    numpy_module : module
        The NumPy module of the same model (attributes not implemented in C).
    """

    def __init__(self, folder: Path, name: str, numpy_module: Any):
        source = Path(folder) / f"{name}.c"
        if not source.is_file():
            raise ModelError(f"{folder} has no C source {source.name}: regenerate it with flmgen derive")
        self._np = numpy_module
        # The contract's constants and the functions without a C version, bound explicitly.
        for item in (*CONSTANTS, "g", "stiffness", "coriolis_vector", "coriolis_matrix", *GENERATED_EXTRAS):
            if item in C_EXTRAS:
                continue
            if hasattr(numpy_module, item):
                setattr(self, item, getattr(numpy_module, item))
        self.library_path = build_shared([source], name, symbols=(f"{name}_f", f"{name}_sdc", f"{name}_mass_matrix"))
        lib = _parametric_defaults(ctypes.CDLL(str(self.library_path)), name, numpy_module)
        ns, nq = int(numpy_module.N_STATES), int(numpy_module.N_COORDS)
        self._ns, self._nq = ns, nq
        self._cf = lib[f"{name}_f"]
        self._cf.argtypes = [_DOUBLE_P, ctypes.c_double, _DOUBLE_P]
        self._cf.restype = ctypes.c_int
        self._csdc = lib[f"{name}_sdc"]
        self._csdc.argtypes = [_DOUBLE_P, ctypes.c_double, _DOUBLE_P, _DOUBLE_P]
        self._csdc.restype = ctypes.c_int
        self._cmass = lib[f"{name}_mass_matrix"]
        self._cmass.argtypes = [_DOUBLE_P, _DOUBLE_P]
        self._cmass.restype = None
        self._scalar = {}
        for what in ("output", "tip_deflection", "energy"):
            fn = lib[f"{name}_{what}"]
            fn.argtypes = [_DOUBLE_P]
            fn.restype = ctypes.c_double
            self._scalar[what] = fn
        self._has_extras = hasattr(numpy_module, "jacobian")
        if self._has_extras:
            p2 = [_DOUBLE_P, _DOUBLE_P]
            for what, args, res in (("jacobian", [_DOUBLE_P, ctypes.c_double, *p2], ctypes.c_int),
                                    ("linearize", [_DOUBLE_P, ctypes.c_double, *p2], ctypes.c_int),
                                    ("equilibrium", [ctypes.c_double, _DOUBLE_P, _DOUBLE_P], ctypes.c_int),
                                    ("sdc_about", [_DOUBLE_P, _DOUBLE_P, ctypes.c_double, *p2], ctypes.c_int),
                                    ("tip_position", p2, None), ("damping", [_DOUBLE_P], None)):
                fn = lib[f"{name}_{what}"]
                fn.argtypes = args
                fn.restype = res
                setattr(self, f"_c_{what}", fn)
        self.lib = lib

    def _columns(self, x, size: int):
        x = np.asarray(x, dtype=float)
        if x.ndim not in (1, 2) or x.shape[0] != size:
            raise ValueError(f"expected shape ({size},) or ({size}, K), got {x.shape}")
        if x.ndim == 1:
            return x, [np.ascontiguousarray(x)]
        return x, [np.ascontiguousarray(x[:, k]) for k in range(x.shape[1])]

    def _status(self, status: int, x: np.ndarray, k: int, batch: bool, *outs: np.ndarray) -> None:
        """Act on the status of a C call at the column *k* of *x*: raise for MASS_NOT_PD; NaN outputs for
        NAN_INPUT / NONFINITE_RESULT (the NumPy module's result there)."""
        if status == MODEL_OK:
            return
        if status == MODEL_MASS_NOT_PD:
            raise _validity_error(self, x[:, k] if batch else x, k if batch else None)
        for o in outs:
            o[k] = np.nan

    def f(self, x, u=0.0):
        """f(x) + g(x) u in C; see the NumPy module (ModelValidityError where M(q) is not positive definite)."""
        x, cols = self._columns(x, self._ns)
        us = np.broadcast_to(np.asarray(u, dtype=float), (len(cols),))
        out = np.empty((len(cols), self._ns))
        for k, xk in enumerate(cols):
            self._status(self._cf(_ptr(xk), float(us[k]), _ptr(out[k])), x, k, x.ndim == 2, out)
        return out[0] if x.ndim == 1 else out.T.copy()

    def sdc(self, x, alpha=1.0):
        """(A(x), B(x)) in C; see the NumPy module (ModelValidityError where M(q) is not positive definite)."""
        x, cols = self._columns(x, self._ns)
        A = np.empty((len(cols), self._ns, self._ns))
        B = np.empty((len(cols), self._ns))
        for k, xk in enumerate(cols):
            self._status(self._csdc(_ptr(xk), float(alpha), _ptr(A[k]), _ptr(B[k])), x, k, x.ndim == 2, A, B)
        if x.ndim == 1:
            return A[0], B[0]
        return np.moveaxis(A, 0, -1).copy(), B.T.copy()

    def mass_matrix(self, q):
        """M(q) in C; see the NumPy module."""
        q, cols = self._columns(q, self._nq)
        M = np.empty((len(cols), self._nq, self._nq))
        for k, qk in enumerate(cols):
            self._cmass(_ptr(qk), _ptr(M[k]))
        return M[0] if q.ndim == 1 else np.moveaxis(M, 0, -1).copy()

    def _scalar_call(self, what: str, x):
        x, cols = self._columns(x, self._ns)
        fn = self._scalar[what]
        vals = np.array([fn(_ptr(xk)) for xk in cols])
        return vals[0] if x.ndim == 1 else vals

    def output(self, x):
        return self._scalar_call("output", x)

    def tip_deflection(self, x):
        return self._scalar_call("tip_deflection", x)

    def energy(self, x):
        return self._scalar_call("energy", x)

    def _require_extras(self, what: str) -> None:
        if not self._has_extras:
            raise ModelError(f"this model has no {what} (generated before it was added): regenerate it")

    def _pairs(self, fn, x, *args):
        """Run a C function returning (A (NS, NS), B (NS)) over the columns of x."""
        x, cols = self._columns(x, self._ns)
        A = np.empty((len(cols), self._ns, self._ns))
        B = np.empty((len(cols), self._ns))
        for k, xk in enumerate(cols):
            self._status(fn(_ptr(xk), *[a(k) for a in args], _ptr(A[k]), _ptr(B[k])), x, k, x.ndim == 2, A, B)
        if x.ndim == 1:
            return A[0], B[0]
        return np.moveaxis(A, 0, -1).copy(), B.T.copy()

    def jacobian(self, x, u=0.0):
        """(df/dx, df/du) at (x, u), in C; see the NumPy module."""
        self._require_extras("jacobian")
        x = np.asarray(x, dtype=float)
        us = np.broadcast_to(np.asarray(u, dtype=float), (1 if x.ndim == 1 else x.shape[-1],))
        return self._pairs(self._c_jacobian, x, lambda k: float(us[k]))

    def linearize(self, x0=None, u0=0.0):
        """(A, B), the Jacobians at (x0, u0) (None: the origin), in C."""
        if not self._has_extras:
            if x0 is not None or u0 != 0.0:
                self._require_extras("linearize(x0, u0)")
            return self.sdc(np.zeros(self._ns))
        A = np.empty((1, self._ns, self._ns))
        B = np.empty((1, self._ns))
        if x0 is None:
            self._status(self._c_linearize(None, float(u0), _ptr(A[0]), _ptr(B[0])), np.zeros(self._ns), 0, False,
                         A, B)
        else:
            x0 = np.ascontiguousarray(finite_state(x0, self._ns))
            self._status(self._c_linearize(_ptr(x0), float(u0), _ptr(A[0]), _ptr(B[0])), x0, 0, False, A, B)
        A, B = A[0], B[0]
        if not hasattr(self._np, "Linearization"):  # generated before issue 12
            return A, B
        C = self._np.output_matrix()
        return self._np.Linearization(A, B[:, None], C, np.zeros((C.shape[0], 1)))

    def sdc_about(self, x, x_eq, alpha=1.0):
        """SDC of the error dynamics about x_eq, in C; see the NumPy module."""
        self._require_extras("sdc_about")
        xe = np.ascontiguousarray(finite_state(x_eq, self._ns))
        return self._pairs(lambda xp, a, A, B: self._c_sdc_about(xp, _ptr(xe), a, A, B), x,
                           lambda k: float(alpha))

    def equilibrium(self, theta_ref):
        """(x_eq, u_eq) at hub angle theta_ref, in C; see the NumPy module."""
        self._require_extras("equilibrium")
        xe = np.empty(self._ns)
        ue = np.zeros(1)
        if self._c_equilibrium(float(theta_ref), _ptr(xe), _ptr(ue)) != 0:
            raise ModelError(f"no static equilibrium at theta_ref = {theta_ref}: singular static stiffness")
        return xe, float(ue[0])

    def tip_position(self, x):
        """Inertial tip position (2[, K]) (m), in C; see the NumPy module."""
        self._require_extras("tip_position")
        x, cols = self._columns(x, self._ns)
        out = np.empty((len(cols), 2))
        for k, xk in enumerate(cols):
            self._c_tip_position(_ptr(xk), _ptr(out[k]))
        return out[0] if x.ndim == 1 else out.T.copy()

    def damping(self):
        """Damping matrix D (N_COORDS, N_COORDS), in C."""
        self._require_extras("damping")
        D = np.empty((self._nq, self._nq))
        self._c_damping(_ptr(D))
        return D


class _BoundLibrary:
    """A parametric model's library with every model function bound to the constants at the defaults.

    ``lib[name]`` returns a callable ``(*args) -> fn(&consts, *args)`` whose ``argtypes`` /
    ``restype`` may be set as for the fixed model's functions (the consts pointer is prepended).
    """

    class _Fn:
        def __init__(self, fn, consts):
            self._fn, self._consts = fn, consts

        @property
        def argtypes(self):
            return self._fn.argtypes[1:]

        @argtypes.setter
        def argtypes(self, args):
            self._fn.argtypes = [ctypes.c_void_p, *args]

        @property
        def restype(self):
            return self._fn.restype

        @restype.setter
        def restype(self, res):
            self._fn.restype = res

        def __call__(self, *args):
            return self._fn(ctypes.addressof(self._consts), *args)

    def __init__(self, lib, consts):
        self._lib, self._consts = lib, consts

    def __getitem__(self, key):
        return self._Fn(self._lib[key], self._consts)


def _parametric_defaults(lib, name: str, numpy_module: Any):
    """*lib* itself for a fixed model; for a parametric one (``resolve_params`` in its NumPy module) the
    library bound to the constants of the defaults (``NAME_consts_init(NAME_params_default())``): the C
    backend runs a parametric model at its default parameters (:mod:`flmgen.sim.parametric_loop` runs others)."""
    if not hasattr(numpy_module, "resolve_params"):
        return lib
    n_par = sum(len(v) if isinstance(v, tuple) else 1 for v in numpy_module.PARAMS.values())

    class Params(ctypes.Structure):
        _fields_ = [("v", ctypes.c_double * n_par)]

    consts = (ctypes.c_double * len(numpy_module.constants()))()
    default = lib[f"{name}_params_default"]
    default.restype, default.argtypes = Params, []
    p = default()
    init = lib[f"{name}_consts_init"]
    init.restype, init.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p]
    if init(ctypes.byref(p), consts) != 0:
        raise ModelError(f"{name}_consts_init rejected the model's own default parameters: regenerate it")
    return _BoundLibrary(lib, consts)
class CChainModule:
    """Module-like wrapper over a compiled serial chain (issue 11): u is a vector (N_INPUTS,).

    ``f``, ``g``, ``sdc``, ``jacobian``, ``mass_matrix``, ``output``, ``tip_deflection``,
    ``tip_position``, ``energy`` and ``damping`` run in C; the rest (constants, ``stiffness``,
    ``coriolis_*``, ``linearize``'s output matrix, mode shapes) is bound from the NumPy module.
    """

    _BOUND = ("stiffness", "coriolis_vector", "coriolis_matrix", "output_matrix", "equilibrium", "mode_shapes",
              "deflection", "Linearization")
    #: the C functions that solve with M(q) and return a NAME_MODEL_* status
    _SOLVING = ("f", "g", "sdc", "jacobian")

    def __init__(self, folder: Path, name: str, numpy_module: Any):
        from flmgen.model.contract import CHAIN_EXTRAS

        source = Path(folder) / f"{name}.c"
        if not source.is_file():
            raise ModelError(f"{folder} has no C source {source.name}: regenerate it with flmgen derive")
        self._np = numpy_module
        for item in (*CONSTANTS, *GENERATED_EXTRAS, *CHAIN_EXTRAS, *self._BOUND):
            if item in ("jacobian", "tip_position", "damping", "sdc_about"):
                continue
            if hasattr(numpy_module, item):
                setattr(self, item, getattr(numpy_module, item))
        self.library_path = build_shared([source], name, symbols=(f"{name}_f", f"{name}_sdc", f"{name}_g"))
        lib = ctypes.CDLL(str(self.library_path))
        self._ns, self._nq = int(numpy_module.N_STATES), int(numpy_module.N_COORDS)
        self._nu, self._nl = int(numpy_module.N_INPUTS), int(numpy_module.N_LINKS)
        d, c = _DOUBLE_P, ctypes.c_double
        sigs = {"f": [d, d, d], "g": [d, d], "sdc": [d, c, d, d], "jacobian": [d, d, d, d],
                "mass_matrix": [d, d], "output": [d, d], "tip_deflection": [d, d], "tip_position": [d, d],
                "damping": [d]}
        self._c = {}
        for what, args in sigs.items():
            fn = lib[f"{name}_{what}"]
            fn.argtypes = args
            fn.restype = ctypes.c_int if what in self._SOLVING else None
            self._c[what] = fn
        self._energy = lib[f"{name}_energy"]
        self._energy.argtypes = [d]
        self._energy.restype = ctypes.c_double
        self.lib = lib

    def _cols(self, x, size: int):
        x = np.asarray(x, dtype=float)
        if x.ndim not in (1, 2) or x.shape[0] != size:
            raise ValueError(f"expected shape ({size},) or ({size}, K), got {x.shape}")
        if x.ndim == 1:
            return x, [np.ascontiguousarray(x)]
        return x, [np.ascontiguousarray(x[:, k]) for k in range(x.shape[1])]

    def _inputs(self, u, count: int) -> list:
        u = np.zeros(self._nu) if u is None else np.asarray(u, dtype=float)
        if u.ndim == 0 and self._nu == 1:
            u = u.reshape(1)
        if u.ndim not in (1, 2) or u.shape[0] != self._nu:
            raise ValueError(f"u must have shape ({self._nu},) or ({self._nu}, K), got {u.shape}")
        if u.ndim == 1:
            return [np.ascontiguousarray(u)] * count
        return [np.ascontiguousarray(u[:, k]) for k in range(u.shape[1])]

    def _run(self, what: str, x, shapes: list, *args, size=None):
        x, cols = self._cols(x, size or self._ns)
        outs = [np.empty((len(cols),) + s) for s in shapes]
        for k, xk in enumerate(cols):
            status = self._c[what](_ptr(xk), *[a(k) for a in args], *[_ptr(o[k]) for o in outs])
            if what not in self._SOLVING or status == MODEL_OK:
                continue
            if status == MODEL_MASS_NOT_PD:
                raise _validity_error(self, xk, k if x.ndim == 2 else None)
            for o in outs:
                o[k] = np.nan
        if x.ndim == 1:
            res = [o[0] for o in outs]
        else:
            res = [np.moveaxis(o, 0, -1).copy() for o in outs]
        return res[0] if len(res) == 1 else tuple(res)

    def f(self, x, u=None):
        """f(x, u) in C; see the NumPy module."""
        n = 1 if np.ndim(x) == 1 else np.shape(x)[1]
        us = self._inputs(u, n)
        return self._run("f", x, [(self._ns,)], lambda k: _ptr(us[k]))

    def g(self, x):
        return self._run("g", x, [(self._ns, self._nu)])

    def sdc(self, x, alpha=1.0):
        return self._run("sdc", x, [(self._ns, self._ns), (self._ns, self._nu)], lambda k: float(alpha))

    def sdc_about(self, x, x_eq, alpha=1.0):
        finite_state(x_eq, self._ns)
        return self.sdc(x, alpha)

    def jacobian(self, x, u=None):
        n = 1 if np.ndim(x) == 1 else np.shape(x)[1]
        us = self._inputs(u, n)
        return self._run("jacobian", x, [(self._ns, self._ns), (self._ns, self._nu)], lambda k: _ptr(us[k]))

    def linearize(self, x0=None, u0=None):
        x0 = np.zeros(self._ns) if x0 is None else finite_state(x0, self._ns)
        A, B = self.jacobian(x0, u0)
        C = self._np.output_matrix(x0)
        return self._np.Linearization(A, B, C, np.zeros((C.shape[0], self._nu)))

    def mass_matrix(self, q):
        return self._run("mass_matrix", q, [(self._nq, self._nq)], size=self._nq)

    def output(self, x):
        return self._run("output", x, [(self._nl,)])

    def tip_deflection(self, x):
        return self._run("tip_deflection", x, [(self._nl,)])

    def tip_position(self, x):
        return self._run("tip_position", x, [(2,)])

    def energy(self, x):
        x, cols = self._cols(x, self._ns)
        vals = np.array([self._energy(_ptr(xk)) for xk in cols])
        return vals[0] if x.ndim == 1 else vals

    def damping(self):
        D = np.empty((self._nq, self._nq))
        self._c["damping"](_ptr(D))
        return D


def finite_state(x, size: int) -> np.ndarray:
    """*x* as a float vector of *size* entries (ValueError otherwise)."""
    x = np.asarray(x, dtype=float)
    if x.shape != (size,):
        raise ValueError(f"expected shape ({size},), got {x.shape}")
    return x


def c_backend(folder: Path, name: str) -> CModule:
    """Backend loader for :data:`flmgen.model.loader.BACKENDS` (key ``"c"``)."""
    module = import_numpy_module(folder, name)
    if hasattr(module, "MODES_PER_LINK"):  # a serial chain: vector inputs
        return CChainModule(folder, name, module)
    return CModule(folder, name, module)
