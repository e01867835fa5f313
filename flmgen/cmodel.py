"""The compiled backend: a generated model's C source behind the NumPy module's interface.

``flmgen.load_model(name, backend="c")`` compiles ``NAME.c`` (cached by a hash
of the sources, flags and compiler, see :mod:`flmgen.cbuild`), loads it with
ctypes and returns a module-like object: ``f``, ``sdc``, ``mass_matrix``,
``output``, ``tip_deflection`` and ``energy`` run in C; the constants and the
functions without a C version (``g``, ``stiffness``, ``coriolis_*``,
``mode_shapes``, ``deflection``) are bound explicitly from the NumPy module
beside it, as :mod:`flmgen.contract` lists them (no attribute forwarding).
Batches (N_STATES, K) are looped in Python over the trailing axis.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from flmgen.cbuild import build_shared
from flmgen.contract import CONSTANTS, GENERATED_EXTRAS
from flmgen.errors import ModelError
from flmgen.modimport import import_numpy_module

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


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
            if hasattr(numpy_module, item):
                setattr(self, item, getattr(numpy_module, item))
        self.library_path = build_shared([source], name, symbols=(f"{name}_f", f"{name}_sdc", f"{name}_mass_matrix"))
        lib = ctypes.CDLL(str(self.library_path))
        ns, nq = int(numpy_module.N_STATES), int(numpy_module.N_COORDS)
        self._ns, self._nq = ns, nq
        self._cf = lib[f"{name}_f"]
        self._cf.argtypes = [_DOUBLE_P, ctypes.c_double, _DOUBLE_P]
        self._cf.restype = None
        self._csdc = lib[f"{name}_sdc"]
        self._csdc.argtypes = [_DOUBLE_P, ctypes.c_double, _DOUBLE_P, _DOUBLE_P]
        self._csdc.restype = None
        self._cmass = lib[f"{name}_mass_matrix"]
        self._cmass.argtypes = [_DOUBLE_P, _DOUBLE_P]
        self._cmass.restype = None
        self._scalar = {}
        for what in ("output", "tip_deflection", "energy"):
            fn = lib[f"{name}_{what}"]
            fn.argtypes = [_DOUBLE_P]
            fn.restype = ctypes.c_double
            self._scalar[what] = fn
        self.lib = lib

    def _columns(self, x, size: int):
        x = np.asarray(x, dtype=float)
        if x.ndim not in (1, 2) or x.shape[0] != size:
            raise ValueError(f"expected shape ({size},) or ({size}, K), got {x.shape}")
        if x.ndim == 1:
            return x, [np.ascontiguousarray(x)]
        return x, [np.ascontiguousarray(x[:, k]) for k in range(x.shape[1])]

    def f(self, x, u=0.0):
        """f(x) + g(x) u in C; see the NumPy module."""
        x, cols = self._columns(x, self._ns)
        us = np.broadcast_to(np.asarray(u, dtype=float), (len(cols),))
        out = np.empty((len(cols), self._ns))
        for k, xk in enumerate(cols):
            self._cf(_ptr(xk), float(us[k]), _ptr(out[k]))
        return out[0] if x.ndim == 1 else out.T.copy()

    def sdc(self, x, alpha=1.0):
        """(A(x), B(x)) in C; see the NumPy module."""
        x, cols = self._columns(x, self._ns)
        A = np.empty((len(cols), self._ns, self._ns))
        B = np.empty((len(cols), self._ns))
        for k, xk in enumerate(cols):
            self._csdc(_ptr(xk), float(alpha), _ptr(A[k]), _ptr(B[k]))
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

    def linearize(self):
        """(A0, B0) at the origin, in C."""
        return self.sdc(np.zeros(self._ns))


def c_backend(folder: Path, name: str) -> CModule:
    """Backend loader for :data:`flmgen.model.BACKENDS` (key ``"c"``)."""
    return CModule(folder, name, import_numpy_module(folder, name))
