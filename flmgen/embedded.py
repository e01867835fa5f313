"""Python access to a model's generated embedded SDRE / Kalman steps (``NAME_sdre.c``).

This is the same compiled code an embedded controller links; the wrapper
exists so it can be tested against the scipy path and timed. Configuration
structs are mirrored with ctypes (their sizes are checked against the C
``sizeof``); the workspaces are opaque buffers of the size the C code reports.
"""

from __future__ import annotations

import ctypes
import json
from pathlib import Path

import numpy as np

from flmgen.cbuild import build_shared
from flmgen.errors import ModelError

_DP = ctypes.POINTER(ctypes.c_double)


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_DP)


def _structs(ns: int):
    class SdreConfig(ctypes.Structure):
        _fields_ = [("r", ctypes.c_double), ("q0", ctypes.c_double * ns), ("q2", ctypes.c_double * ns),
                    ("alpha", ctypes.c_double), ("weights_on_error", ctypes.c_int)]

    class KfConfig(ctypes.Structure):
        _fields_ = [("p", ctypes.c_int), ("H", ctypes.c_double * (ns * ns)), ("V", ctypes.c_double * (ns * ns)),
                    ("KWKt", ctypes.c_double * (ns * ns)), ("noise_on_input", ctypes.c_int),
                    ("w", ctypes.c_double), ("alpha", ctypes.c_double)]

    return SdreConfig, KfConfig


class EmbeddedSDRE:
    """Compiled ``NAME_sdre_control`` and ``NAME_kf_derivative`` of one generated model.

    Parameters
    ----------
    folder : path
        Generated model folder (NAME.c, NAME_sdre.c, care.c, model.json).
    """

    def __init__(self, folder: str | Path):
        folder = Path(folder)
        name = folder.name
        sources = [folder / f"{name}.c", folder / f"{name}_sdre.c"]
        missing = [p.name for p in sources + [folder / "model.json"] if not p.is_file()]
        if missing:
            raise ModelError(f"{folder} lacks {', '.join(missing)}: regenerate it with flmgen derive")
        self.name = name
        self.ns = ns = int(json.loads((folder / "model.json").read_text())["n_states"])
        self.lib = lib = ctypes.CDLL(str(build_shared(sources, f"{name}_sdre")))
        sizes = lib[f"{name}_sdre_sizes"]
        sizes.restype, sizes.argtypes = ctypes.c_ulong, [ctypes.c_int]
        self._SdreConfig, self._KfConfig = _structs(ns)
        if (sizes(0), sizes(2)) != (ctypes.sizeof(self._SdreConfig), ctypes.sizeof(self._KfConfig)):
            raise ModelError(f"{name}_sdre config layout differs from this flmgen version: regenerate the model")
        self._sdre_ws = ctypes.create_string_buffer(sizes(1))
        self._kf_ws = ctypes.create_string_buffer(sizes(3))
        self._control = lib[f"{name}_sdre_control"]
        self._control.restype = ctypes.c_int
        self._kf = lib[f"{name}_kf_derivative"]
        self._kf.restype = ctypes.c_int
        self._u = ctypes.c_double()
        self.reset()

    def reset(self) -> None:
        """Forget the warm starts and held gains of both steps."""
        self.lib[f"{self.name}_sdre_init"](self._sdre_ws)
        self.lib[f"{self.name}_kf_init"](self._kf_ws)

    def sdre_config(self, base, gain, r: float, alpha: float = 1.0, on_error: bool = True):
        """Build the controller config: Q(z) = diag(base + gain z^2), R = r."""
        cfg = self._SdreConfig()
        cfg.r, cfg.alpha, cfg.weights_on_error = float(r), float(alpha), int(bool(on_error))
        cfg.q0[:] = [float(v) for v in base]
        cfg.q2[:] = [float(v) for v in gain]
        return cfg

    def kf_config(self, H, V, alpha: float = 1.0, w: float | None = None, KWKt=None):
        """Build the filter config; give *w* (noise on the input, K = G(xhat)) or *KWKt*."""
        H = np.atleast_2d(np.asarray(H, dtype=float))
        p, ns = H.shape
        V = np.atleast_2d(np.asarray(V, dtype=float))
        if ns != self.ns or V.shape != (p, p) or not 1 <= p <= ns or (w is None) == (KWKt is None):
            raise ModelError("kf_config needs H (p, NS), V (p, p) and exactly one of w, KWKt")
        cfg = self._KfConfig()
        cfg.p, cfg.alpha = p, float(alpha)
        cfg.H[: p * ns] = H.ravel().tolist()
        cfg.V[: p * p] = V.ravel().tolist()
        if w is not None:
            cfg.noise_on_input, cfg.w = 1, float(w)
        else:
            cfg.KWKt[:] = np.asarray(KWKt, dtype=float).ravel().tolist()
        return cfg

    def control(self, cfg, x, x_ref) -> tuple[float, int]:
        """One controller step: (u, CARE status)."""
        x = np.ascontiguousarray(x, dtype=float)
        x_ref = np.ascontiguousarray(x_ref, dtype=float)
        status = self._control(ctypes.byref(cfg), _ptr(x), _ptr(x_ref), self._sdre_ws, ctypes.byref(self._u))
        return self._u.value, status

    def kf_derivative(self, cfg, xhat, u: float, y) -> tuple[np.ndarray, int]:
        """One filter evaluation: (xhat_dot, CARE status)."""
        xhat = np.ascontiguousarray(xhat, dtype=float)
        y = np.ascontiguousarray(np.atleast_1d(y), dtype=float)
        out = np.empty(self.ns)
        status = self._kf(ctypes.byref(cfg), _ptr(xhat), ctypes.c_double(u), _ptr(y), self._kf_ws, _ptr(out))
        return out, status
