"""A two-input test model: two independent copies of the committed ``generated/flm2`` side by side.

Presented as a 2-link arm would be: ``N_LINKS = N_INPUTS = 2``,
``x = [theta1, theta1_dot, theta2, theta2_dot, delta1_1, delta1_1_dot, delta1_2,
delta1_2_dot, delta2_1, ..., delta2_2_dot]``, ``u = [tau1, tau2]``, ``JOINT_STATES``,
``LINK_MODE_STATES``; every function is flm2's applied to each copy through the index
permutation (flm2 as flmgen loads it, with the unified API). Since the two copies do not
interact, everything the runtime computes for the pair must equal what it computes for two
single-link models (the independent check of the paths with several inputs,
``tests/flmgen/control/test_multi_input.py``).

:func:`write_c_folder` writes the matching C model (``pair.c``: ``pair_f`` / ``pair_sdc``
with the chain signatures, calling flm2's C functions) and the embedded step rendered by
:func:`flmgen.derive.emit.step.render_embedded_step` from a hand-built description, as
:mod:`flmgen.paper.compiled` does for the paper preset.
"""

from __future__ import annotations

import json
import types
from pathlib import Path

import numpy as np
from conftest import GENERATED

NAME = "pair"
#: x indices of link 1's and link 2's single-link states [theta, theta_dot, d1, d1_dot, d2, d2_dot]
PERM = (np.array([0, 1, 4, 5, 6, 7]), np.array([2, 3, 8, 9, 10, 11]))
NS = 12


def _split(x):
    x = np.asarray(x, dtype=float)
    return x[PERM[0]], x[PERM[1]]


def _join(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    out = np.empty((NS,) + a.shape[1:])
    out[PERM[0]] = a
    out[PERM[1]] = b
    return out


def make_module(single=None) -> types.SimpleNamespace:
    """The pair as a model module (a namespace with the contract's constants and functions)."""
    if single is None:
        from flmgen.model.loader import load_model

        single = load_model(GENERATED / "flm2").module
    m1 = single
    names = ("theta1", "theta1_dot", "theta2", "theta2_dot", "delta1_1", "delta1_1_dot", "delta1_2",
             "delta1_2_dot", "delta2_1", "delta2_1_dot", "delta2_2", "delta2_2_dot")
    units = ("rad", "rad/s") * 2 + ("m", "m/s") * 4

    def f(x, u=None):
        a, b = _split(x)
        u = np.zeros(2) if u is None else np.asarray(u, dtype=float)
        return _join(m1.f(a, u[0:1]), m1.f(b, u[1:2]))

    def g(x):
        a, b = _split(x)
        ga, gb = np.asarray(m1.g(a))[:, 0], np.asarray(m1.g(b))[:, 0]
        out = np.zeros((NS, 2) + ga.shape[1:])
        out[PERM[0], 0] = ga
        out[PERM[1], 1] = gb
        return out

    def _blocks(pairs):
        (aa, ba), (ab, bb) = pairs
        A = np.zeros((NS, NS))
        B = np.zeros((NS, 2))
        A[np.ix_(PERM[0], PERM[0])] = aa
        A[np.ix_(PERM[1], PERM[1])] = ab
        B[PERM[0], 0] = np.asarray(ba).ravel()
        B[PERM[1], 1] = np.asarray(bb).ravel()
        return A, B

    def sdc(x, alpha=1.0):
        a, b = _split(x)
        return _blocks((m1.sdc(a, alpha), m1.sdc(b, alpha)))

    def sdc_about(x, x_eq, alpha=1.0):
        return sdc(x, alpha)

    def equilibrium(theta_ref):
        x_eq = np.zeros(NS)
        x_eq[[0, 2]] = np.broadcast_to(np.asarray(theta_ref, dtype=float), (2,))
        return x_eq, np.zeros(2)

    def linearize(x0=None, u0=None):
        if x0 is not None or not (u0 is None or np.all(np.asarray(u0) == 0)):
            raise NotImplementedError("the test pair linearises at the origin only")
        lin = m1.linearize()
        A, B = _blocks(((lin[0], lin[1]), (lin[0], lin[1])))
        c1 = np.asarray(lin[2])[:3]  # theta, y, tip_deflection of one link
        C = np.zeros((6, NS))
        for k, p in enumerate(PERM):
            for r in range(3):
                C[2 * r + k, p] = c1[r]
        return A, B, C, np.zeros((6, 2))

    # q = [theta1, theta2, d1_1, d1_2, d2_1, d2_2]; single q = [theta, d1, d2]
    qperm = (np.array([0, 2, 3]), np.array([1, 4, 5]))

    def mass_matrix(q):
        q = np.asarray(q, dtype=float)
        M = np.zeros((6, 6))
        M[np.ix_(qperm[0], qperm[0])] = m1.mass_matrix(q[qperm[0]])
        M[np.ix_(qperm[1], qperm[1])] = m1.mass_matrix(q[qperm[1]])
        return M

    def stiffness():
        K = np.zeros((6, 6))
        for p in qperm:
            K[np.ix_(p, p)] = m1.stiffness()
        return K

    def coriolis_vector(x):
        a, b = _split(x)
        out = np.zeros(6)
        out[qperm[0]], out[qperm[1]] = m1.coriolis_vector(a), m1.coriolis_vector(b)
        return out

    def coriolis_matrix(x):
        a, b = _split(x)
        C = np.zeros((6, 6))
        C[np.ix_(qperm[0], qperm[0])] = m1.coriolis_matrix(a)
        C[np.ix_(qperm[1], qperm[1])] = m1.coriolis_matrix(b)
        return C

    def output(x):
        a, b = _split(x)
        return np.concatenate([np.asarray(m1.output(a)), np.asarray(m1.output(b))])

    def tip_deflection(x):
        a, b = _split(x)
        return np.concatenate([np.asarray(m1.tip_deflection(a)), np.asarray(m1.tip_deflection(b))])

    def energy(x):
        a, b = _split(x)
        return m1.energy(a) + m1.energy(b)

    link = dict(m1.PARAMS["links"][0])
    return types.SimpleNamespace(
        N_MODES=4, N_STATES=NS, N_COORDS=6, N_LINKS=2, N_INPUTS=2, MODES_PER_LINK=(2, 2),
        STATE_NAMES=names, STATE_UNITS=units, INPUT_NAMES=("tau1", "tau2"),
        OUTPUT_NAMES=("theta1", "theta2", "y1", "y2", "tip_deflection1", "tip_deflection2"),
        JOINT_STATES=(0, 2), LINK_MODE_STATES=((4, 6), (8, 10)),
        PARAMS={"links": (link, dict(link))}, NATURAL_FREQUENCIES_HZ=tuple(m1.NATURAL_FREQUENCIES_HZ) * 2,
        SOURCE_HASH="pair-of-" + m1.SOURCE_HASH, MODE_FAMILY=m1.MODE_FAMILY, SYMMETRY="rotation",
        HAS_GRAVITY=False, f=f, g=g, sdc=sdc, sdc_about=sdc_about, equilibrium=equilibrium, linearize=linearize,
        mass_matrix=mass_matrix, stiffness=stiffness, coriolis_vector=coriolis_vector,
        coriolis_matrix=coriolis_matrix, output=output, tip_deflection=tip_deflection, energy=energy,
    )


def description(module) -> dict:
    """The few description fields the embedded-step templates need (cf. flmgen.paper.compiled)."""
    import flmgen

    return {"name": NAME, "n_states": NS, "n_modes": 4, "n_coords": 6, "n_inputs": 2, "n_links": 2,
            "state_names": list(module.STATE_NAMES), "state_units": dict(zip(module.STATE_NAMES, module.STATE_UNITS)),
            "joint_states": list(module.JOINT_STATES),
            "link_mode_states": [list(v) for v in module.LINK_MODE_STATES],
            "input_hash": module.SOURCE_HASH, "generator": {"name": "flmgen", "version": flmgen.__version__},
            "source": "tests/pair_model.py (two flm2 side by side)"}


C_WRAPPER = r"""
/* ---- pair: two flm2 side by side in the chain state ordering (tests/pair_model.py) ---- */
#include "pair.h"
#include "pair_chol.inc"

static const int PAIR_P[2][6] = {{0, 1, 4, 5, 6, 7}, {2, 3, 8, 9, 10, 11}};

/* the status of a pair call: the first failing link's (flm2's codes, which pair.h repeats) */
int pair_f(const double x[12], const double u[2], double xdot[12])
{
    double s[6], d[6];
    int l, i, sl, st = 0;
    for (l = 0; l < 2; ++l) {
        for (i = 0; i < 6; ++i) s[i] = x[PAIR_P[l][i]];
        sl = flm2_f(s, &u[l], d);
        if (st == 0) st = sl;
        for (i = 0; i < 6; ++i) xdot[PAIR_P[l][i]] = d[i];
    }
    if (st != 0)
        for (i = 0; i < 12; ++i) xdot[i] = 0.0;
    return st;
}

int pair_sdc(const double x[12], double alpha, double A[144], double B[24])
{
    double s[6], a[36], b[6];
    int l, i, j, st = 0;
    for (i = 0; i < 144; ++i) A[i] = 0.0;
    for (i = 0; i < 24; ++i) B[i] = 0.0;
    for (l = 0; l < 2 && st == 0; ++l) {
        for (i = 0; i < 6; ++i) s[i] = x[PAIR_P[l][i]];
        st = flm2_sdc(s, alpha, a, b);
        for (i = 0; i < 6; ++i) {
            for (j = 0; j < 6; ++j) A[PAIR_P[l][i] * 12 + PAIR_P[l][j]] = a[i * 6 + j];
            B[PAIR_P[l][i] * 2 + l] = b[i];
        }
    }
    if (st != 0) {
        for (i = 0; i < 144; ++i) A[i] = 0.0;
        for (i = 0; i < 24; ++i) B[i] = 0.0;
    }
    return st;
}
"""

C_HEADER = """/* pair.h -- two flm2 side by side, chain signatures (tests/pair_model.py). */
#ifndef PAIR_H
#define PAIR_H
#define pair_N_STATES 12
#define pair_N_INPUTS 2
#define pair_N_LINKS 2
#define PAIR_MODEL_OK 0
#define PAIR_MODEL_MASS_NOT_PD 1
#define PAIR_MODEL_NAN_INPUT 2
#define PAIR_MODEL_NONFINITE_RESULT 3
int pair_f(const double x[12], const double u[2], double xdot[12]);
int pair_sdc(const double x[12], double alpha, double A[144], double B[24]);
int pair_chol_factor(int n, const double *A, double *L);
void pair_chol_solve(int n, const double *L, double *B, int nrhs);
#endif
"""


def write_c_folder(dest: Path, module) -> Path:
    """Write ``dest/pair/`` (pair.c with flm2.c inlined, pair.h, flm2.h, the embedded step, model.json)."""
    from flmgen.derive.emit.step import render_embedded_step

    folder = Path(dest) / NAME
    folder.mkdir(parents=True, exist_ok=True)
    desc = description(module)
    files = {"pair.c": (GENERATED / "flm2" / "flm2.c").read_text() + C_WRAPPER, "pair.h": C_HEADER,
             "flm2.h": (GENERATED / "flm2" / "flm2.h").read_text(),
             "model.json": json.dumps(desc, sort_keys=True, indent=1) + "\n"}
    files.update(render_embedded_step(desc))
    for name, text in files.items():
        (folder / name).write_text(text)
    return folder
