"""A model that leaves its validity region on purpose: the committed ``generated/flm2``, except that for
|theta| > THETA_GATE twice s0 is taken from M_thetatheta(q), s0 the Schur complement of M_thetatheta in
M(0) (what the hub adds beyond the modes), so M(q) is not positive definite there (for the small
deflections of these runs); below the gate it is flm2. Written as a model folder ``gate/``.

Every model flmgen derives has a mass matrix positive definite by construction, so no physical state
takes one out of its validity region short of an overflow; this test model does, at |theta| = THETA_GATE,
in every function that factorises M(q) (NumPy ``f``/``sdc``/..., C ``gate_f``/``gate_sdc``/..., and so
the embedded step, the compiled loop and the FMU), through the generated code's own pivot test. It
exercises the paths that stop such a run honestly (the error, the rows so far, exit status 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from conftest import GENERATED, import_generated

NAME = "gate"
#: |theta| (rad) at which M_thetatheta, and with it M(q), stops being positive definite
THETA_GATE = 1.0

_C_DYNAMICS_END = "\n}\n\n"  # the end of flm2.c's static dynamics(x, M, r)
_PY_DYNAMICS_END = "\n    return M, r\n"


def gate_drop() -> float:
    """What M_thetatheta loses past the gate (kg m^2): 2 s0, s0 = M_00 - M_0d M_dd^-1 M_d0 of flm2's M(0)."""
    m = np.asarray(import_generated(GENERATED / "flm2").mass_matrix(np.zeros(3)), dtype=float)
    return float(2.0 * (m[0, 0] - m[0, 1:] @ np.linalg.solve(m[1:, 1:], m[1:, 0])))


def _gate_c(text: str, drop: float) -> str:
    start = text.index("static void dynamics(")
    end = text.index(_C_DYNAMICS_END, start)
    gate = f"\n    if (fabs(x[0]) > {THETA_GATE!r}) M[0] -= {drop!r};\n}}\n\n"
    return text[:end] + gate + text[end + len(_C_DYNAMICS_END):]


def _gate_py(text: str, drop: float) -> str:
    start = text.index("def _dynamics(")
    end = text.index(_PY_DYNAMICS_END, start)
    gate = f"\n    M[0, 0] = M[0, 0] - np.where(np.abs(x[0]) > {THETA_GATE!r}, {drop!r}, 0.0)\n    return M, r\n"
    return text[:end] + gate + text[end + len(_PY_DYNAMICS_END):]


def write_gate_folder(dest: Path) -> Path:
    """Write ``dest/gate/``: every file of generated/flm2 renamed (flm2 -> gate), with the gate in
    ``_dynamics`` (NumPy) and ``dynamics`` (C); return the folder."""
    folder = Path(dest) / NAME
    folder.mkdir(parents=True, exist_ok=True)
    drop = gate_drop()
    for src in sorted((GENERATED / "flm2").iterdir()):
        if not src.is_file():
            continue
        text = src.read_text().replace("flm2", NAME).replace("FLM2", NAME.upper())
        if src.name == "flm2.c":
            text = _gate_c(text, drop)
        elif src.name == "flm2.py":
            text = _gate_py(text, drop)
        (folder / src.name.replace("flm2", NAME)).write_text(text)
    return folder
