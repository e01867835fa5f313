"""The paper's printed model (:mod:`flmgen.paper.model`) as C, for the compiled closed loop.

The ``paper`` preset is a NumPy module with no generated folder, so
``--backend c --solver fast`` could not run it in :mod:`flmgen.sim.compiled_loop`.
:func:`compiled_paper_model` writes ``paper.c`` -- ``paper_f`` and
``paper_sdc`` with the signatures of a generated model's ``NAME_f`` /
``NAME_sdc`` -- and, rendered by the same templates as every generated model
(:func:`flmgen.derive.emit.render.render_embedded_step`), the embedded SDRE / filter
step ``paper_sdre.[ch]`` with its private solver, into a folder of the build
cache, and returns the ``paper`` model pointing at it with ``backend="c"``, so
:func:`flmgen.sim.scenario.run_case` runs it in the compiled loop on exactly the
step a generated model uses. Everything else (output, tip deflection, the
pointwise checks) stays the NumPy module's.

The C text is produced from the module's own constants (printed with
``repr``, which round-trips every double), following ``_f_one`` and
``_sdc_one`` operation for operation; ``tests/test_paper_compiled.py``
checks it against the NumPy functions and the whole compiled loop against
the Python sampled loop. Like a generated model's, ``paper_f`` and ``paper_sdc``
return a status (``PAPER_MODEL_*``, the codes of
:data:`flmgen.derive.emit.render.MODEL_STATUS`): the inputs are checked, M(d) must pass the
pivot test of :data:`flmgen.model.contract.MASS_PIVOT_RTOL` (factorised with its constant
modal block first, whose pivots pass, the pivot of theta is the Schur complement s(d),
compared with m11(d)) and the outputs must be finite; otherwise every output is 0.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from pathlib import Path

from flmgen.errors import ModelError
from flmgen.model.contract import MASS_PIVOT_RTOL


def c_source() -> str:
    """The C99 source of ``paper_f`` and ``paper_sdc`` (eq. 10 as printed)."""
    import flmgen.paper.model as pm

    z, u, w = pm._Z, pm._U, pm._W
    k = pm._K
    c = {
        "P00": pm._P00, "P01": pm._P01, "P10": pm._P10, "P11": pm._P11,
        "Q00": pm._Q00, "Q01": pm._Q01, "Q10": pm._Q10, "Q11": pm._Q11,
        "K11": float(k[1, 1]), "K12": float(k[1, 2]), "K21": float(k[2, 1]), "K22": float(k[2, 2]),
        "S0": float(pm._SCHUR_0), "SD11": pm.M11_D11, "SD22": pm.M11_D22, "SD12": pm.M11_D12,
        "Z11": float(z[1, 1]), "Z12": float(z[1, 2]), "Z21": float(z[2, 1]), "Z22": float(z[2, 2]),
        "U1": float(u[1]), "U2": float(u[2]), "W0": float(w[0]), "W1": float(w[1]), "W2": float(w[2]),
        "MD0": pm.M11_0, "MD11": pm.M11_D11, "MD22": pm.M11_D22, "MD12": pm.M11_D12,
    }
    defs = "\n".join(f"#define {key} ({float(val)!r})" for key, val in c.items())
    return f"""/* paper.c -- the paper's eq. (10) AS PRINTED (flmgen.paper.model), written by flmgen.paper.compiled.
 * x = [theta, theta_dot, d1, d1_dot, d2, d2_dot]; M(d) z = r solved with the Schur complement
 * s(d) = S0 + SD11 d1^2 + SD22 d2^2 + SD12 d1 d2: z = Z r + U (W . r) / s (Z has a zero first row, U0 = 1). */
{defs}
#include <math.h>

#include "paper.h"
#include "paper_chol.inc"

static double schur(double d1, double d2) {{ return S0 + SD11 * d1 * d1 + SD22 * d2 * d2 + SD12 * d1 * d2; }}

/* 1 if the n values are finite */
static int all_finite(int n, const double *v)
{{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}}

/* every output 0.0 (a failed call); returns status */
static int safe_out(double *a, int na, double *b, int nb, int status)
{{
    int i;
    for (i = 0; i < na; ++i) a[i] = 0.0;
    for (i = 0; i < nb; ++i) b[i] = 0.0;
    return status;
}}

/* The pivot test of M(d): the pivot of theta after the constant modal block is s, against m11(d). */
static int pivot_ok(double d1, double d2, double s)
{{
    const double m11 = MD0 + MD11 * d1 * d1 + MD22 * d2 * d2 + MD12 * d1 * d2;
    return s > PAPER_MASS_PIVOT_RTOL * m11 && s < HUGE_VAL;
}}

int paper_f(const double *x, double u, double *xdot)
{{
    double td, d1, dd1, d2, dd2, t2, r0, r1, r2, s, wr;
    if (!all_finite(6, x) || !isfinite(u)) return safe_out(xdot, 6, xdot, 0, PAPER_MODEL_NAN_INPUT);
    td = x[1], d1 = x[2], dd1 = x[3], d2 = x[4], dd2 = x[5], t2 = td * td;
    r0 = u - td * (d1 * (P00 * dd1 + P01 * dd2) + d2 * (P10 * dd1 + P11 * dd2));
    r1 = t2 * (Q00 * d1 + Q01 * d2) - K11 * d1 - K12 * d2;
    r2 = t2 * (Q10 * d1 + Q11 * d2) - K21 * d1 - K22 * d2;
    s = schur(d1, d2);
    if (!pivot_ok(d1, d2, s)) return safe_out(xdot, 6, xdot, 0, PAPER_MODEL_MASS_NOT_PD);
    wr = (W0 * r0 + W1 * r1 + W2 * r2) / s;
    xdot[0] = td;
    xdot[1] = wr;
    xdot[2] = dd1;
    xdot[3] = (Z11 * r1 + Z12 * r2) + U1 * wr;
    xdot[4] = dd2;
    xdot[5] = (Z21 * r1 + Z22 * r2) + U2 * wr;
    if (!all_finite(6, xdot)) return safe_out(xdot, 6, xdot, 0, PAPER_MODEL_NONFINITE_RESULT);
    return PAPER_MODEL_OK;
}}

int paper_sdc(const double *x, double alpha, double *A, double *B)
{{
    double td, d1, dd1, d2, dd2, w, s;
    double F[3][7] = {{{{0}}}};
    int i, j;
    if (!all_finite(6, x) || !isfinite(alpha)) return safe_out(A, 36, B, 6, PAPER_MODEL_NAN_INPUT);
    td = x[1], d1 = x[2], dd1 = x[3], d2 = x[4], dd2 = x[5];
    w = -(1.0 - 0.5 * alpha) * td, s = schur(d1, d2);
    if (!pivot_ok(d1, d2, s)) return safe_out(A, 36, B, 6, PAPER_MODEL_MASS_NOT_PD);
    F[0][1] = -0.5 * alpha * (d1 * (P00 * dd1 + P01 * dd2) + d2 * (P10 * dd1 + P11 * dd2));
    F[0][3] = w * (P00 * d1 + P10 * d2);
    F[0][5] = w * (P01 * d1 + P11 * d2);
    F[0][6] = 1.0;
    F[1][1] = td * (Q00 * d1 + Q01 * d2);
    F[1][2] = -K11;
    F[1][4] = -K12;
    F[2][1] = td * (Q10 * d1 + Q11 * d2);
    F[2][2] = -K21;
    F[2][4] = -K22;
    for (i = 0; i < 36; ++i) A[i] = 0.0;
    A[0 * 6 + 1] = A[2 * 6 + 3] = A[4 * 6 + 5] = 1.0;
    for (j = 0; j < 7; ++j) {{
        double wf = (W0 * F[0][j] + W1 * F[1][j] + W2 * F[2][j]) / s;
        double z0 = wf, z1 = (Z11 * F[1][j] + Z12 * F[2][j]) + U1 * wf, z2 = (Z21 * F[1][j] + Z22 * F[2][j]) + U2 * wf;
        if (j < 6) {{
            A[1 * 6 + j] = z0;
            A[3 * 6 + j] = z1;
            A[5 * 6 + j] = z2;
        }} else {{
            B[0] = 0.0; B[1] = z0; B[2] = 0.0; B[3] = z1; B[4] = 0.0; B[5] = z2;
        }}
    }}
    if (!all_finite(36, A) || !all_finite(6, B)) return safe_out(A, 36, B, 6, PAPER_MODEL_NONFINITE_RESULT);
    return PAPER_MODEL_OK;
}}
"""


def header() -> str:
    """``paper.h``: the signatures, the ``PAPER_MODEL_*`` codes (those of a generated model) and the tolerance."""
    from flmgen.derive.emit.render import MODEL_STATUS

    codes = "".join(f"#define PAPER_MODEL_{name} {code}\n" for code, name, _ in MODEL_STATUS)
    return f"""/* paper.h -- the paper's eq. (10) AS PRINTED as C (flmgen.paper.compiled); see paper.c.
 * paper_f and paper_sdc return PAPER_MODEL_OK, or (every output 0.0) PAPER_MODEL_MASS_NOT_PD (M(d) fails
 * the pivot test of PAPER_MASS_PIVOT_RTOL), PAPER_MODEL_NAN_INPUT or PAPER_MODEL_NONFINITE_RESULT. */
#ifndef PAPER_H
#define PAPER_H
#define PAPER_N_STATES 6
{codes}#define PAPER_MASS_PIVOT_RTOL {MASS_PIVOT_RTOL!r}
int paper_f(const double *x, double u, double *xdot);
int paper_sdc(const double *x, double alpha, double *A, double *B);
int paper_chol_factor(int n, const double *A, double *L);
void paper_chol_solve(int n, const double *L, double *B, int nrhs);
#endif
"""


def _description() -> dict:
    """The few description fields the embedded-step templates need (see flmgen.derive.emit.render.step_context)."""
    import flmgen
    import flmgen.paper.model as pm

    return {"name": "paper", "n_states": pm.N_STATES, "n_modes": pm.N_MODES, "n_coords": pm.N_COORDS,
            "state_names": list(pm.STATE_NAMES), "state_units": dict(zip(pm.STATE_NAMES, pm.STATE_UNITS)),
            "input_hash": pm.SOURCE_HASH, "generator": {"name": "flmgen", "version": flmgen.__version__},
            "source": "flmgen.paper.model (the paper's eq. 10 as printed)"}


def source_files() -> dict[str, str]:
    """Every file of the compiled paper model: paper.[ch], the embedded step and model.json."""
    import json

    from flmgen.derive.emit.render import render_embedded_step

    desc = _description()
    files = {"paper.c": c_source(), "paper.h": header(), "model.json": json.dumps(desc, sort_keys=True, indent=1) + "\n"}
    files.update(render_embedded_step(desc))
    return files


def source_folder() -> Path:
    """A build-cache folder holding the compiled paper model (written on first use, keyed by the sources' hash)."""
    from flmgen.model.cbuild import cache_dir

    files = source_files()
    digest = hashlib.sha256("".join(k + "\0" + files[k] for k in sorted(files)).encode()).hexdigest()[:16]
    folder = cache_dir() / f"paper-model-{digest}" / "paper"  # the folder is named after the model
    for name, text in sorted(files.items()):
        path = folder / name
        if not path.is_file() or path.read_text() != text:
            folder.mkdir(parents=True, exist_ok=True)
            tmp = folder / f".{name}.{os.getpid()}"
            tmp.write_text(text)
            os.replace(tmp, path)
    return folder


def compiled_paper_model(model):
    """*model* (the ``paper`` preset) pointing at the C transcription, ``backend="c"``.

    Raises
    ------
    ModelError
        If *model* is not the paper preset.
    """
    if model.name != "paper" or model.folder is not None:
        raise ModelError(f"compiled_paper_model needs the 'paper' preset, got {model.name!r}")
    return dataclasses.replace(model, folder=source_folder(), backend="c")
