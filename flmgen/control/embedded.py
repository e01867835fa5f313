"""Python access to a model's generated embedded SDRE / Kalman steps (``NAME_sdre.c``).

This is the same compiled code an embedded controller links and the code
flmgen's compiled closed loop (:mod:`flmgen.sim.compiled_loop`) runs; the wrapper
exists so it can be tested against the scipy path and timed. Configuration
structs are mirrored with ctypes (their sizes are checked against the C
``sizeof``); the workspaces are opaque buffers of the size the C code reports.

The contract of the C steps (written in ``NAME_sdre.h``):

* status codes (:data:`STATUS`): OK 0, HELD 1, INITIAL 2, NO_GAIN 3, FAILED 4,
  NAN_INPUT 5, BAD_CONFIG 6, BAD_ARGUMENT 7, NULL_ARGUMENT 8, UNINITIALISED 9,
  NONFINITE_RESULT 10, MASS_NOT_PD 11 (a model call of the step -- ``NAME_sdc`` at the
  state, ``NAME_f`` in the filter's RK4 stages, ... -- reported that M(q) is not positive
  definite: the state left the model's validity region);
* safe values: nothing non-finite is ever written; on any status other than
  OK / HELD / INITIAL the torque is ``u = 0``, the filter derivative
  ``xhat_dot = 0`` and a filter step returns the estimate unchanged;
* first-step policy: the CARE at the current state; on failure the optional
  retry hook (here: scipy, :meth:`EmbeddedSDRE.set_scipy_retry`), then the
  fallback (``regularize``: ``Q + eps*max|Q|*I``, eps in 1e-8, 1e-6, 1e-4;
  ``raise`` = C ``FALLBACK_NONE``: status FAILED), then the last accepted
  gain (HELD) or, before any gain was accepted, the gain of the CARE at the
  origin linearisation ``A(0), B(0)`` with the same Q (INITIAL); if that fails
  too, NO_GAIN;
* the filter is integrated by :meth:`EmbeddedSDRE.kf_step`: one filter CARE
  at ``xhat``, the gain, ``u`` and ``y`` held over one classical RK4 step.

The step of every model takes and returns the torques as ``u[NU]`` (``n_inputs`` of ``model.json``):
``cfg.r`` holds one weight per joint torque (R = diag(r)), :meth:`EmbeddedSDRE.control` returns
``u`` (NU,), the filter steps take ``u`` (NU,) and :meth:`EmbeddedSDRE.gain` is (NU, NS).

Wrong shapes, dtypes or config types raise :class:`flmgen.errors.ParameterError`
before anything reaches C.

What the tests check: the steps against scipy and against the Python loop (about 1e-12 in the
states with the same noise); the contract under AddressSanitizer and UndefinedBehaviorSanitizer
(``tests/flmgen/control/test_sanitizers.py``: a harness drives the steps over normal, extreme,
NaN, inf, denormal and bad-config inputs, fresh and after a good step, plus hypothesis-generated
call sequences, and fails on any sanitizer report, any non-finite output or an OK status for a
non-finite input); and the NU-input step against independent single-link models side by side
(``tests/flmgen/control/test_multi_input.py``: the two-input gain equals the two single-link gains
in blocks, and the two-input closed loop equals the two single-link runs).
"""

from __future__ import annotations

import ctypes
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flmgen.errors import ModelError, ParameterError
from flmgen.model.cbuild import build_shared
from flmgen.model.contract import STEP_STATUS

_D = ctypes.c_double
_DP = ctypes.POINTER(ctypes.c_double)

#: status codes of the embedded steps (``NAME_STEP_*``), checked against the C names on load
STATUS: dict[str, int] = {name: code for code, name, _ in STEP_STATUS}
STATUS_NAMES: dict[int, str] = {v: k for k, v in STATUS.items()}
#: statuses with which a gain was applied
GAIN_APPLIED = (STATUS["OK"], STATUS["HELD"], STATUS["INITIAL"])
#: ``cfg.fallback`` values for flmgen's fallback names
FALLBACK_CODES: dict[str, int] = {"hold": 0, "regularize": 1, "raise": 2}
#: regularisation steps of the "regularize" fallback
REGULARIZE_EPS: tuple[float, ...] = (1e-8, 1e-6, 1e-4)
#: counter names of ``NAME_step_stats`` in order
STAT_FIELDS = ("solves", "failures", "held", "initial", "regularized", "retried", "cold_restarts")

#: the retry hook signature ``int fn(void *ctx, int n, int m, A, B, Q, R, P)``
RETRY_FN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_int, ctypes.c_int, _DP, _DP, _DP, _DP, _DP)


class StepStats(ctypes.Structure):
    """``NAME_step_stats`` (the counters of one workspace)."""

    _fields_ = [(f, ctypes.c_long) for f in STAT_FIELDS] + [("worst_residual", _D)]

    def as_dict(self, prefix: str) -> dict:
        """``{prefix_care_<counter>: value}`` (the metrics schema of :mod:`flmgen.sim.compiled_loop`)."""
        out = {f"{prefix}_care_{f}": int(getattr(self, f)) for f in STAT_FIELDS}
        out[f"{prefix}_care_worst_residual"] = float(self.worst_residual)
        return out


def _scipy_retry(ctx, n, m, a, b, q, r, p) -> int:
    """Retry hook: scipy's CARE solver (any exception -> failure; never raises into C)."""
    try:
        import scipy.linalg

        A = np.ctypeslib.as_array(a, (n, n)).copy()
        B = np.ctypeslib.as_array(b, (n, m)).copy()
        Q = np.ctypeslib.as_array(q, (n, n)).copy()
        R = np.ctypeslib.as_array(r, (m, m)).copy()
        P = scipy.linalg.solve_continuous_are(A, B, Q, R)
        if not np.all(np.isfinite(P)):
            return 1
        np.ctypeslib.as_array(p, (n * n,))[:] = P.ravel()
        return 0
    except Exception:  # noqa: BLE001 -- a callback must not raise into C; the C side then falls back
        return 1


#: one ctypes callback object for the process (kept alive here)
SCIPY_RETRY = RETRY_FN(_scipy_retry)


def structs(ns: int, nu: int = 1, n_params: int = 0):
    """ctypes mirrors of ``NAME_sdre_config`` and ``NAME_kf_config`` for *ns* states, *nu* inputs.

    A parametric model's configs end with ``NAME_params params``, a struct of *n_params* doubles.
    """
    extra = [("params", _D * n_params)] if n_params else []

    class SdreConfig(ctypes.Structure):
        _fields_ = [("r", _D * nu), ("q0", _D * ns), ("q2", _D * ns), ("alpha", _D),
                    ("weights_on_error", ctypes.c_int), ("fallback", ctypes.c_int), ("regularize_eps", _D * 3), *extra]

    class KfConfig(ctypes.Structure):
        _fields_ = [("p", ctypes.c_int), ("H", _D * (ns * ns)), ("V", _D * (ns * ns)), ("KWKt", _D * (ns * ns)),
                    ("noise_on_input", ctypes.c_int), ("w", _D), ("alpha", _D), ("fallback", ctypes.c_int),
                    ("regularize_eps", _D * 3), *extra]

    return SdreConfig, KfConfig


def param_layout(desc: dict) -> tuple[tuple[str, int, tuple[float, ...]], ...]:
    """``NAME_params`` of a parametric model's description: ``(name, count, defaults)`` per field, in order;
    ``()`` for a fixed model."""
    par = desc.get("parametric")
    if not par:
        return ()
    out = []
    for p in par["params"]:
        d = p["default"]
        vals = tuple(float(v) for v in d) if isinstance(d, list) else (float(d),)
        out.append((p["name"], len(vals), vals))
    return tuple(out)


def param_aliases(desc: dict) -> dict[str, str]:
    """The other spellings a parametric model accepts for its parameters (alias -> name; ``payload_mass``, on
    one link ``length``, ...: :func:`flmgen.derive.parametric.param_aliases`); ``{}`` for a fixed model."""
    par = desc.get("parametric") or {}
    return dict(par.get("aliases", {}))


def pack_params(layout, values: dict | None, aliases: dict | None = None) -> list[float]:
    """The doubles of ``NAME_params`` for *values* (a dict of the model's run-time parameter names, e.g.
    ``link1.length``, or their *aliases*; missing keys take the defaults). Unknown keys, a parameter given
    twice or wrong counts are a ParameterError; the values themselves are validated by the C step
    (``NAME_params_check``: a bad value is BAD_CONFIG)."""
    names = {nm for nm, _, _ in layout}
    aliases = aliases or {}
    given: dict = {}
    for key, v in (values or {}).items():
        name = key if key in names else aliases.get(key)
        if name is None:
            also = f"; also accepted: {', '.join(sorted(aliases))}" if aliases else ""
            raise ParameterError(f"unknown parameter {key!r} (known: {', '.join(sorted(names))}{also})")
        if name in given:
            raise ParameterError(f"parameter {name!r} is given twice (under two spellings)")
        given[name] = v
    values = given
    out: list[float] = []
    for name, count, default in layout:
        v = values.get(name, default)
        items = list(v) if count > 1 or isinstance(v, (list, tuple, np.ndarray)) else [v]
        if len(items) != count:
            raise ParameterError(f"parameter {name!r} must have {count} value(s), got {len(items)}")
        out += [_scalar(name, z) for z in items]
    return out


def _vector(name: str, a, n: int | None) -> np.ndarray:
    """*a* as a contiguous float64 vector of length *n* (None: any length >= 1)."""
    arr = np.asarray(a)
    if arr.dtype.kind not in "fiu" or arr.dtype == np.bool_:
        raise ParameterError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n) or arr.shape[0] == 0:
        want = f"({n},)" if n is not None else "(k,), k >= 1"
        raise ParameterError(f"{name} must have shape {want}, got {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float64)


def _scalar(name: str, v) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} must be a real number, got {type(v).__name__}")
    return float(v)


@dataclass
class Library:
    """A loaded ``NAME.c + NAME_sdre.c`` library and its struct types."""

    name: str
    ns: int
    lib: ctypes.CDLL
    SdreConfig: type
    KfConfig: type
    sizes: tuple[int, ...]
    nu: int = 1
    #: ``NAME_params`` fields of a parametric model (:func:`param_layout`), () for a fixed one
    params_layout: tuple = ()
    #: other accepted spellings of its parameters (:func:`param_aliases`)
    params_aliases: dict = field(default_factory=dict)


_LIBS: dict[str, Library] = {}


def load_library(folder: str | Path, extra_sources=(), extra_flags=(), stem: str = "sdre",
                 extra_symbols=()) -> Library:
    """Compile (cached) and load a model's embedded steps; check the struct layouts and status names.

    *extra_sources* / *extra_flags* are compiled in too (the fast loop's driver).
    """
    folder = Path(folder)
    name = folder.name
    sources = [folder / f"{name}.c", folder / f"{name}_sdre.c"]
    needed = sources + [folder / f"{name}_care.c", folder / f"{name}_care.h", folder / "model.json"]
    missing = [p.name for p in needed if not p.is_file()]
    if missing:
        raise ModelError(f"{folder} lacks {', '.join(missing)}: regenerate it with flmgen derive")
    desc = json.loads((folder / "model.json").read_text())
    ns = int(desc["n_states"])
    nu = int(desc.get("n_inputs", 1))
    layout, aliases = param_layout(desc), param_aliases(desc)
    # NAME_care.c is #included by NAME_sdre.c, not compiled on its own, so the build
    # cache (which hashes sources and headers) would not see an edit to it: its
    # hash enters the flags.
    care = hashlib.sha256((folder / f"{name}_care.c").read_bytes()).hexdigest()[:16]
    path = str(build_shared([*sources, *extra_sources], f"{name}_{stem}",
                            flags=("-std=c99", "-O2", f"-DFLMGEN_CARE_COPY=0x{care}", *extra_flags),
                            include_dirs=[folder],
                            symbols=(f"{name}_sdre_control", f"{name}_kf_step", f"{name}_sdre_sizes", *extra_symbols)))
    if path in _LIBS:
        return _LIBS[path]
    lib = ctypes.CDLL(path)
    sizes_fn = getattr(lib, f"{name}_sdre_sizes")
    sizes_fn.restype, sizes_fn.argtypes = ctypes.c_ulong, [ctypes.c_int]
    sdre_t, kf_t = structs(ns, nu, sum(count for _, count, _ in layout))
    sizes = tuple(int(sizes_fn(i)) for i in range(5))
    if (sizes[0], sizes[2], sizes[4]) != (ctypes.sizeof(sdre_t), ctypes.sizeof(kf_t), ctypes.sizeof(StepStats)):
        raise ModelError(f"{name}_sdre struct layout differs from this flmgen version: regenerate the model")
    names = getattr(lib, f"{name}_step_status_name")
    names.restype, names.argtypes = ctypes.c_char_p, [ctypes.c_int]
    if any(names(code).decode() != label for label, code in STATUS.items()):
        raise ModelError(f"{name}_sdre status codes differ from this flmgen version: regenerate the model")
    for fn, args in {
        "sdre_control": [ctypes.c_void_p, _DP, _DP, ctypes.c_void_p, _DP],
        "sdre_control_held": [ctypes.c_void_p, _DP, _DP, ctypes.c_void_p, _DP],
        "kf_derivative": [ctypes.c_void_p, _DP, _DP, _DP, ctypes.c_void_p, _DP],
        "kf_step": [ctypes.c_void_p, _DP, _DP, _DP, _D, ctypes.c_void_p, _DP],
        "kf_propagate": [ctypes.c_void_p, _DP, _DP, _DP, _D, ctypes.c_void_p, _DP],
    }.items():
        f = getattr(lib, f"{name}_{fn}")
        f.restype, f.argtypes = ctypes.c_int, args
    for which in ("sdre", "kf"):
        getattr(lib, f"{name}_{which}_init").argtypes = [ctypes.c_void_p]
        getattr(lib, f"{name}_{which}_init").restype = None
        getattr(lib, f"{name}_{which}_set_care_hook").argtypes = [ctypes.c_void_p, RETRY_FN, ctypes.c_void_p]
        getattr(lib, f"{name}_{which}_set_care_hook").restype = None
        getattr(lib, f"{name}_{which}_stats").argtypes = [ctypes.c_void_p, ctypes.POINTER(StepStats)]
        getattr(lib, f"{name}_{which}_stats").restype = None
    getattr(lib, f"{name}_sdre_get_gain").restype = ctypes.c_int
    getattr(lib, f"{name}_sdre_get_gain").argtypes = [ctypes.c_void_p, _DP]
    getattr(lib, f"{name}_sdre_config_paper").restype = sdre_t
    getattr(lib, f"{name}_kf_config_paper").restype = None
    getattr(lib, f"{name}_kf_config_paper").argtypes = [ctypes.c_int, ctypes.POINTER(kf_t)]
    out = _LIBS[path] = Library(name, ns, lib, sdre_t, kf_t, sizes, nu=nu, params_layout=layout,
                                params_aliases=aliases)
    return out


class EmbeddedSDRE:
    """Compiled ``NAME_sdre_control`` and the filter steps of one generated model.

    Parameters
    ----------
    folder : path
        Generated model folder (NAME.c, NAME_sdre.c, NAME_care.[ch], model.json).
    library : Library, optional
        An already loaded library of this model (from :func:`load_library`).
    """

    def __init__(self, folder: str | Path, library: Library | None = None):
        L = library if library is not None else load_library(folder)
        self.name, self.ns, self.lib, self.nu = L.name, L.ns, L.lib, L.nu
        self._SdreConfig, self._KfConfig = L.SdreConfig, L.KfConfig
        self.params_layout, self._aliases = L.params_layout, L.params_aliases
        self._params = pack_params(self.params_layout, None)
        self.sdre_ws = ctypes.create_string_buffer(L.sizes[1])
        self.kf_ws = ctypes.create_string_buffer(L.sizes[3])
        self._fn = {k: getattr(self.lib, f"{self.name}_{k}") for k in
                    ("sdre_control", "sdre_control_held", "kf_derivative", "kf_step", "kf_propagate")}
        self._u = np.zeros(self.nu)
        self._retry = False
        self.reset()

    # --- workspaces ---------------------------------------------------------------
    def reset(self) -> None:
        """Forget the warm starts, held gains and counters of both steps (the retry setting stays)."""
        getattr(self.lib, f"{self.name}_sdre_init")(self.sdre_ws)
        getattr(self.lib, f"{self.name}_kf_init")(self.kf_ws)
        self.set_scipy_retry(self._retry)

    def set_scipy_retry(self, on: bool = True) -> None:
        """Install (or remove) scipy's CARE solver as the retry hook of both steps."""
        self._retry = bool(on)
        hook = SCIPY_RETRY if on else RETRY_FN()
        for which, ws in (("sdre", self.sdre_ws), ("kf", self.kf_ws)):
            getattr(self.lib, f"{self.name}_{which}_set_care_hook")(ws, hook, None)

    def stats(self) -> dict:
        """Counters of both workspaces in the metrics schema (``sdre_care_*``, ``filter_care_*``)."""
        out = {}
        for which, ws, prefix in (("sdre", self.sdre_ws, "sdre"), ("kf", self.kf_ws, "filter")):
            st = StepStats()
            getattr(self.lib, f"{self.name}_{which}_stats")(ws, ctypes.byref(st))
            out.update(st.as_dict(prefix))
        return out

    def set_params(self, values: dict | None) -> None:
        """A parametric model's parameters (its run-time parameter names such as ``link1.length``, or their
        aliases; None: the defaults), written into every config made
        afterwards (:meth:`sdre_config`, :meth:`kf_config`, the paper configs). ParameterError for a fixed model."""
        if not self.params_layout:
            raise ParameterError(f"model {self.name!r} is not parametric: its parameters are fixed in the code")
        self._params = pack_params(self.params_layout, values, self._aliases)

    def _with_params(self, cfg):
        if self.params_layout:
            cfg.params[:] = self._params
        return cfg

    # --- configs ------------------------------------------------------------------
    def sdre_config(self, base, gain, r, alpha: float = 1.0, on_error: bool = True,
                    fallback: str = "hold", eps=REGULARIZE_EPS):
        """Controller config: ``Q(z) = diag(base + gain z^2)``, ``R``, flmgen's *fallback* name.

        *r* is a number (``R = r I``) or one value per input (``R = diag(r)``).

        Values are copied as given (the C step validates them on every call and
        returns BAD_CONFIG); only shapes and types are checked here.
        """
        base = _vector("base", base, self.ns)
        gain = _vector("gain", gain, self.ns)
        eps = _vector("eps", eps, 3)
        if fallback not in FALLBACK_CODES:
            raise ParameterError(f"unknown fallback {fallback!r}; use one of {tuple(FALLBACK_CODES)}")
        cfg = self._SdreConfig()
        rv = np.asarray(r)
        cfg.r[:] = (np.full(self.nu, _scalar("r", r)) if rv.ndim == 0 else _vector("r", rv, self.nu)).tolist()
        cfg.alpha = _scalar("alpha", alpha)
        cfg.weights_on_error = int(bool(on_error))
        cfg.fallback = FALLBACK_CODES[fallback]
        cfg.q0[:] = base.tolist()
        cfg.q2[:] = gain.tolist()
        cfg.regularize_eps[:] = eps.tolist()
        return self._with_params(cfg)

    def kf_config(self, H, V, alpha: float = 1.0, w: float | None = None, KWKt=None, fallback: str = "hold",
                  eps=REGULARIZE_EPS):
        """Filter config; give *w* (noise on the input, K = G(xhat)) or *KWKt* (NS, NS).

        H is (p, NS), V (p, p); V is stored with row stride p.
        """
        H = np.asarray(H)
        V = np.asarray(V)
        if H.dtype.kind not in "fiu" or V.dtype.kind not in "fiu":
            raise ParameterError("H and V must be real numeric arrays")
        if H.ndim != 2 or H.shape[1] != self.ns or not 1 <= H.shape[0] <= self.ns:
            raise ParameterError(f"H must have shape (p, {self.ns}) with 1 <= p <= {self.ns}, got {H.shape}")
        p = H.shape[0]
        if V.shape != (p, p):
            raise ParameterError(f"V must have shape ({p}, {p}), got {V.shape}")
        if (w is None) == (KWKt is None):
            raise ParameterError("kf_config needs exactly one of w, KWKt")
        if fallback not in FALLBACK_CODES:
            raise ParameterError(f"unknown fallback {fallback!r}; use one of {tuple(FALLBACK_CODES)}")
        cfg = self._KfConfig()
        cfg.p, cfg.alpha = p, _scalar("alpha", alpha)
        cfg.H[: p * self.ns] = np.asarray(H, dtype=float).ravel().tolist()
        cfg.V[: p * p] = np.asarray(V, dtype=float).ravel().tolist()
        if w is not None:
            cfg.noise_on_input, cfg.w = 1, _scalar("w", w)
        else:
            k = np.asarray(KWKt)
            if k.dtype.kind not in "fiu" or k.shape != (self.ns, self.ns):
                raise ParameterError(f"KWKt must be a real ({self.ns}, {self.ns}) array, got {k.shape}")
            cfg.KWKt[:] = np.asarray(k, dtype=float).ravel().tolist()
        cfg.fallback = FALLBACK_CODES[fallback]
        cfg.regularize_eps[:] = _vector("eps", eps, 3).tolist()
        return self._with_params(cfg)

    def paper_sdre_config(self):
        """``NAME_sdre_config_paper()``."""
        return self._with_params(getattr(self.lib, f"{self.name}_sdre_config_paper")())

    def paper_kf_config(self, full: bool = True):
        """``NAME_kf_config_paper(full, &cfg)`` (kf-full, or kf-hub for full=False)."""
        cfg = self._KfConfig()
        getattr(self.lib, f"{self.name}_kf_config_paper")(int(bool(full)), ctypes.byref(cfg))
        return self._with_params(cfg)

    def _check_cfg(self, cfg, kind):
        if not isinstance(cfg, kind):
            raise ParameterError(f"config must be a {kind.__name__} of this model (use sdre_config / kf_config)")

    def _y(self, cfg, y) -> np.ndarray:
        arr = np.atleast_1d(np.asarray(y))
        return _vector("y", arr, int(cfg.p) if 1 <= cfg.p <= self.ns else None)

    def gain(self) -> np.ndarray | None:
        """The held controller gain K (NU, NS) (``u = -K (x - x_ref)``), None before the first gain."""
        k = np.zeros(self.ns * self.nu)
        ok = getattr(self.lib, f"{self.name}_sdre_get_gain")(self.sdre_ws, k.ctypes.data_as(_DP))
        if not ok:
            return None
        return k.reshape(self.nu, self.ns)

    def _u_out(self):
        return self._u.ctypes.data_as(_DP)

    def _u_value(self):
        return self._u.copy()

    def _u_in(self, u):
        """The filter's torque argument: a checked (NU,) array (a number where NU = 1) and its pointer."""
        arr = _vector("u", np.atleast_1d(np.asarray(u)), self.nu)
        return arr.ctypes.data_as(_DP), arr

    # --- steps --------------------------------------------------------------------
    def control(self, cfg, x, x_ref) -> tuple[np.ndarray, int]:
        """One controller step (CARE at *x*): ``(u (NU,) N m, status)``."""
        self._check_cfg(cfg, self._SdreConfig)
        x, x_ref = _vector("x", x, self.ns), _vector("x_ref", x_ref, self.ns)
        status = self._fn["sdre_control"](ctypes.byref(cfg), x.ctypes.data_as(_DP), x_ref.ctypes.data_as(_DP),
                                          self.sdre_ws, self._u_out())
        return self._u_value(), status

    def control_held(self, cfg, x, x_ref) -> tuple[np.ndarray, int]:
        """``u = -K (x - x_ref)`` with the held gain (no CARE): ``(u, status)``."""
        self._check_cfg(cfg, self._SdreConfig)
        x, x_ref = _vector("x", x, self.ns), _vector("x_ref", x_ref, self.ns)
        status = self._fn["sdre_control_held"](ctypes.byref(cfg), x.ctypes.data_as(_DP),
                                               x_ref.ctypes.data_as(_DP), self.sdre_ws, self._u_out())
        return self._u_value(), status

    def kf_derivative(self, cfg, xhat, u, y) -> tuple[np.ndarray, int]:
        """One filter evaluation (a filter CARE at *xhat*): ``(xhat_dot (NS,), status)``; *u* (NU,)."""
        self._check_cfg(cfg, self._KfConfig)
        xhat, y = _vector("xhat", xhat, self.ns), self._y(cfg, y)
        out = np.empty(self.ns)
        uarg, keep = self._u_in(u)
        status = self._fn["kf_derivative"](ctypes.byref(cfg), xhat.ctypes.data_as(_DP), uarg,
                                           y.ctypes.data_as(_DP), self.kf_ws, out.ctypes.data_as(_DP))
        del keep
        return out, status

    def kf_step(self, cfg, xhat, u, y, dt: float, held: bool = False) -> tuple[np.ndarray, int]:
        """One RK4 step of eq. 20 of *dt* s, the gain solved once at *xhat* (or the held one if *held*).

        Returns ``(xhat_next (NS,), status)``.
        """
        self._check_cfg(cfg, self._KfConfig)
        xhat, y = _vector("xhat", xhat, self.ns), self._y(cfg, y)
        out = np.empty(self.ns)
        fn = self._fn["kf_propagate" if held else "kf_step"]
        uarg, keep = self._u_in(u)
        status = fn(ctypes.byref(cfg), xhat.ctypes.data_as(_DP), uarg, y.ctypes.data_as(_DP),
                    _scalar("dt", dt), self.kf_ws, out.ctypes.data_as(_DP))
        del keep
        return out, status
