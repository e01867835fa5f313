"""The compiled backend: a generated model's C source behind the NumPy module's interface.

``flmgen.load_model(name, backend="c")`` compiles ``NAME.c`` (cached by a hash of the sources, flags
and compiler, see :mod:`flmgen.model.cbuild`), loads it with ctypes and returns a
:class:`CompiledModel`, a module-like object for every model: ``f``, ``g``, ``sdc``, ``jacobian``,
``mass_matrix``, ``output``, ``tip_deflection``, ``tip_position``, ``energy`` and ``damping`` run in C
(``u`` is ``const double u[NU]``, ``output`` and ``tip_deflection`` write NL values), and with gravity
``equilibrium`` and ``sdc_about`` too; the constants and the functions without a C version
(``stiffness``, ``coriolis_*``, ``mode_shapes``, ``deflection``, the output matrices of
``linearize``) are bound explicitly from the NumPy module beside it, as
:mod:`flmgen.model.contract` lists them (no attribute forwarding). Batches (N_STATES, K) are looped
in Python over the trailing axis.

The C functions that solve with M(q) return a status (``NAME_MODEL_*`` of ``NAME.h``):
``MASS_NOT_PD`` becomes :class:`flmgen.errors.ModelValidityError` naming the state (and the
first failing column of a batch, and the failing pivot, recomputed in Python by
:func:`mass_pivot_failure` from ``NAME_mass_matrix``), with the message of the NumPy module;
``NAN_INPUT`` and ``NONFINITE_RESULT`` leave NaN in the outputs, as the NumPy module's
arithmetic would (a non-finite state is not tested).
"""

from __future__ import annotations

import ctypes
import json
from pathlib import Path
from typing import Any

import numpy as np

from flmgen.errors import ModelError, ModelValidityError, ParameterError
from flmgen.model.bound import bind
from flmgen.model.cbuild import build_shared
from flmgen.model.contract import CONSTANTS, MASS_PIVOT_RTOL, MODEL_STATUS
from flmgen.model.numpy_import import import_numpy_module

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)
#: ``NAME_MODEL_*`` of a generated C model (flmgen.model.contract.MODEL_STATUS)
MODEL_OK, MODEL_MASS_NOT_PD, MODEL_NAN_INPUT, MODEL_NONFINITE_RESULT = (code for code, _, _ in MODEL_STATUS)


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


class CompiledModel:
    """Module-like wrapper over a compiled generated model (any number of links and inputs).

    Parameters
    ----------
    folder : Path
        Generated model folder holding NAME.c, NAME.h, NAME.py and model.json.
    name : str
    numpy_module : module
        The NumPy module of the same model (constants and the functions without a C version).
    params : dict, optional
        A parametric model's run-time parameters, as the module's ``resolve_params`` returns them: the C
        functions run on the constants ``NAME_consts_init`` builds from them, the NumPy ones are bound to them
        (:func:`flmgen.model.bound.bind`) and ``PARAM_VALUES`` holds them (the compiled closed loop's
        parameters). None: the defaults.
    """

    #: bound from the NumPy module
    _BOUND = ("stiffness", "coriolis_vector", "coriolis_matrix", "mode_shapes", "deflection", "Linearization",
              "LINK_MODE_SHAPES", "PARAMS_HASH", "EXACT_FREQUENCIES_HZ", "HAS_GRAVITY", "SYMMETRY", "FEATURES",
              "MASS_PIVOT_RTOL", "ModelValidityError", "ROTOR_STATES")
    #: the C functions that solve with M(q) and return a NAME_MODEL_* status
    _SOLVING = ("f", "g", "sdc", "jacobian", "sdc_about")

    def __init__(self, folder: Path, name: str, numpy_module: Any, params: dict | None = None):
        source = Path(folder) / f"{name}.c"
        if int(numpy_module.N_INPUTS) == 0:
            raise ModelError(f"model {name!r} has no input (every joint is locked, 'link[1].locked'): it has no C "
                             "module (its functions take the joint torques); use the numpy backend")
        if not source.is_file():
            raise ModelError(f"{folder} has no C source {source.name}: regenerate it with flmgen derive")
        self._np = numpy_module if params is None else bind(numpy_module, params)
        for item in (*CONSTANTS, *self._BOUND):
            if hasattr(self._np, item):
                setattr(self, item, getattr(self._np, item))
        if params is not None:
            self.PARAM_VALUES = dict(params)
        self.library_path = build_shared([source], name, flags=("-std=c99", "-O2"),
                                         symbols=(f"{name}_f", f"{name}_sdc", f"{name}_g"))
        lib = _parametric_constants(ctypes.CDLL(str(self.library_path)), name, Path(folder), numpy_module, params)
        self._ns, self._nq = int(numpy_module.N_STATES), int(numpy_module.N_COORDS)
        self._nu, self._nl = int(numpy_module.N_INPUTS), int(numpy_module.N_LINKS)
        self._gravity = bool(getattr(numpy_module, "HAS_GRAVITY", False))
        d, c = _DOUBLE_P, ctypes.c_double
        sigs = {"f": [d, d, d], "g": [d, d], "sdc": [d, c, d, d], "jacobian": [d, d, d, d],
                "mass_matrix": [d, d], "output": [d, d], "tip_deflection": [d, d], "tip_position": [d, d],
                "damping": [d]}
        if self._gravity:
            sigs.update({"sdc_about": [d, d, c, d, d], "equilibrium": [d, d, d]})
        self._c = {}
        for what, args in sigs.items():
            fn = lib[f"{name}_{what}"]
            fn.argtypes = args
            fn.restype = ctypes.c_int if what in (*self._SOLVING, "equilibrium") else None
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
        if u.ndim == 0 and self._nu == 1:  # a Python number where NU = 1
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
            for o in outs:  # NAN_INPUT / NONFINITE_RESULT: NaN, as the NumPy module's arithmetic
                o[k] = np.nan
        if x.ndim == 1:
            res = [o[0] for o in outs]
        else:
            res = [np.moveaxis(o, 0, -1).copy() for o in outs]
        return res[0] if len(res) == 1 else tuple(res)

    def f(self, x, u=None):
        """f(x, u) in C; see the NumPy module (ModelValidityError where M(q) is not positive definite)."""
        n = 1 if np.ndim(x) == 1 else np.shape(x)[1]
        us = self._inputs(u, n)
        return self._run("f", x, [(self._ns,)], lambda k: _ptr(us[k]))

    def g(self, x):
        """g(x) (NS, NU[, K]) in C."""
        return self._run("g", x, [(self._ns, self._nu)])

    def sdc(self, x, alpha=1.0):
        """(A(x), B(x) (NS, NU)) in C."""
        return self._run("sdc", x, [(self._ns, self._ns), (self._ns, self._nu)], lambda k: float(alpha))

    def sdc_about(self, x, x_eq, alpha=1.0):
        """The SDC of the error dynamics about x_eq (in C with gravity; without, theta_1 enters nothing and it is
        :meth:`sdc`)."""
        xe = np.ascontiguousarray(finite_state(x_eq, self._ns))
        if not self._gravity:
            return self.sdc(x, alpha)
        return self._run("sdc_about", x, [(self._ns, self._ns), (self._ns, self._nu)], lambda k: _ptr(xe),
                         lambda k: float(alpha))

    def jacobian(self, x, u=None):
        """(df/dx, df/du (NS, NU)) at (x, u), in C."""
        n = 1 if np.ndim(x) == 1 else np.shape(x)[1]
        us = self._inputs(u, n)
        return self._run("jacobian", x, [(self._ns, self._ns), (self._ns, self._nu)], lambda k: _ptr(us[k]))

    def linearize(self, x0=None, u0=None):
        """Linearization(A, B, C, D) at (x0, u0) (None: the origin, zero torques): A, B in C, the output
        matrices C, D from the NumPy module."""
        x0 = None if x0 is None else finite_state(x0, self._ns)
        A, B = self.jacobian(np.zeros(self._ns) if x0 is None else x0, u0)
        lin = self._np.linearize(x0, u0)
        return self._np.Linearization(A, B, lin[2], lin[3])

    def equilibrium(self, theta_ref):
        """(x_eq, u_eq (NU,)) at the free joints' angles theta_ref (rad, a number or (NU,); in C with gravity)."""
        if not self._gravity:
            return self._np.equilibrium(theta_ref)
        theta = np.ascontiguousarray(np.broadcast_to(np.asarray(theta_ref, dtype=float), (self._nu,)))
        xe, ue = np.empty(self._ns), np.zeros(self._nu)
        if self._c["equilibrium"](_ptr(theta), _ptr(xe), _ptr(ue)) != 0:
            raise ModelError(f"no static equilibrium at theta_ref = {theta_ref}: the static stiffness is singular "
                             "or Newton's method on the static residual does not converge")
        return xe, ue

    def mass_matrix(self, q):
        """``M(q)`` (NQ, NQ) at the coordinates q (NQ,) (rad, m), from the C model."""
        return self._run("mass_matrix", q, [(self._nq, self._nq)], size=self._nq)

    def output(self, x):
        """``y_i = alpha_i + v_i(L_i)/L_i`` (rad), (NL,) or (NL, K), from the C model."""
        return self._run("output", x, [(self._nl,)])

    def tip_deflection(self, x):
        """``v_i(L_i)`` in the link frames (m), (NL,) or (NL, K), from the C model."""
        return self._run("tip_deflection", x, [(self._nl,)])

    def tip_position(self, x):
        """Position of the last tip in the base frame (m), (2,) or (2, K), from the C model."""
        return self._run("tip_position", x, [(2,)])

    def energy(self, x):
        """``T + V`` (J), a float for x (NS,) or (K,) for x (NS, K), from the C model."""
        x, cols = self._cols(x, self._ns)
        vals = np.array([self._energy(_ptr(xk)) for xk in cols])
        return vals[0] if x.ndim == 1 else vals

    def damping(self):
        """The damping matrix ``D`` (NQ, NQ), N m s/rad and N s/m, from the C model."""
        D = np.empty((self._nq, self._nq))
        self._c["damping"](_ptr(D))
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


def _parametric_constants(lib, name: str, folder: Path, numpy_module: Any, params: dict | None = None):
    """*lib* itself for a fixed model; for a parametric one (``parametric`` in its ``model.json``) the
    library bound to the constants ``NAME_consts_init`` builds from *params* (keys of ``PARAM_DEFAULTS``,
    resolved) or, for None, from ``NAME_params_default()``.

    Raises
    ------
    ParameterError
        *params* for a model that is not parametric, or parameters ``NAME_params_check`` refuses (its status).
    """
    par = json.loads((folder / "model.json").read_text()).get("parametric")
    if not par:
        if params is not None:
            raise ParameterError(f"model {name!r} is not parametric, so it takes no params: derive it with "
                                 "flmgen derive --parametric")
        return lib
    n_par = sum(len(p["default"]) if isinstance(p["default"], list) else 1 for p in par["params"])

    class Params(ctypes.Structure):
        _fields_ = [("v", ctypes.c_double * n_par)]

    consts = (ctypes.c_double * len(numpy_module.constants()))()
    if params is None:
        default = lib[f"{name}_params_default"]
        default.restype, default.argtypes = Params, []
        p = default()
    else:   # the fields of NAME_params in the order of the parametric section, a list's values in turn
        values = [v for q in par["params"] for v in
                  (params[q["name"]] if isinstance(q["default"], list) else [params[q["name"]]])]
        p = Params((ctypes.c_double * n_par)(*values))
    init = lib[f"{name}_consts_init"]
    init.restype, init.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p]
    status = init(ctypes.byref(p), consts)
    if status != 0 and params is None:
        raise ModelError(f"{name}_consts_init rejected the model's own default parameters: regenerate it")
    if status != 0:
        what = lib[f"{name}_params_status_name"]
        what.restype, what.argtypes = ctypes.c_char_p, [ctypes.c_int]
        raise ParameterError(f"{name}_params_check refused the parameters: {what(status).decode()}")
    return _BoundLibrary(lib, consts)
def finite_state(x, size: int) -> np.ndarray:
    """*x* as a float vector of *size* entries (ValueError otherwise)."""
    x = np.asarray(x, dtype=float)
    if x.shape != (size,):
        raise ValueError(f"expected shape ({size},), got {x.shape}")
    return x


def c_backend(folder: Path, name: str, params: dict | None = None) -> CompiledModel:
    """Backend loader for :data:`flmgen.model.loader.BACKENDS` (key ``"c"``); *params* a parametric model's
    run-time parameters (resolved; None: the defaults)."""
    return CompiledModel(folder, name, import_numpy_module(folder, name), params)
