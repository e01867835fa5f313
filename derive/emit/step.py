"""The embedded SDRE / filter step of any C model: its template context and its files.

A C model that provides ``NAME_f(x, u[NU], xdot)`` and ``NAME_sdc(x, alpha, A, B[NS*NU])`` gets its embedded step
(``c/sdre.[ch].j2``, ``c/chol.c.j2``) and its private copy of the CARE solver from here: every generated model
(through :func:`flmgen.derive.emit.render.render`) and the paper preset's hand-written C
(:mod:`flmgen.paper.compiled`). Nothing here needs sympy, so the runtime can render a step.
"""

from __future__ import annotations

import re
from importlib import resources

from flmgen.control.embedded import REGULARIZE_EPS
from flmgen.errors import ParameterError
from flmgen.model.contract import STEP_STATUS
from flmgen.templates import environment

#: Solver sources of flmgen/csrc from which every model gets its own private,
#: prefixed copy (``NAME_care.h``, ``NAME_care.c``, see :func:`private_solver`).
SOLVER_SOURCES: tuple[str, ...] = ("care.h", "care.c")

_CARE_LOWER = re.compile(r"\bcare_")
_CARE_UPPER = re.compile(r"\bCARE_")


def _step_layout(desc: dict) -> tuple[int, list[int], list[list[int]]]:
    """``(n_inputs, joint_states, link_mode_states)`` of a description."""
    nu = int(desc["n_inputs"])
    joints = [int(i) for i in desc["joint_states"]]
    links = [[int(i) for i in link] for link in desc["link_mode_states"]]
    return nu, joints, links


def _paper_settings(ns: int, joints: list[int], links: list[list[int]]) -> dict:
    """Section 6's weights and filter design for the C initialisers (mirrors flmgen.control.sdre.paper_weights
    and flmgen.control.kalman.paper_design, joint by joint and link by link; a test checks it); *joints* the
    encoders' states (the rotor angle of an elastic joint)."""
    modes = [i for link in links for i in link]
    q2 = [100.0 if i in modes else 10.0 for i in range(ns)]
    v = [0.1] * len(joints) + [0.3 if k == 0 else 1.5 for link in links for k in range(len(link))]
    return {"r": repr(2.0), "q0": [repr(1.0)] * ns, "q2": [repr(q) for q in q2],
            "eps": [repr(e) for e in REGULARIZE_EPS], "kf_full_idx": joints + modes, "kf_full_v": [repr(x) for x in v],
            "kf_hub_p": len(joints), "w": repr(0.5)}


def step_context(desc: dict) -> dict:
    """What the embedded-step templates (``c/sdre.[ch].j2``) and ``c/chol.c.j2`` print.

    Needs ``name``, ``n_states``, ``n_inputs``, ``joint_states``, ``link_mode_states``, ``state_names``,
    ``state_units`` (a dict by name), ``input_hash`` and ``generator.version`` of a description, and
    ``features`` and ``parametric`` where the model has them, so a hand-written C model (the paper preset,
    :mod:`flmgen.paper.compiled`) gets the same step as a generated one.
    The step calls ``NAME_f(x, u[NU], xdot)``, ``NAME_sdc(x, alpha, A, B[NS*NU])`` and, with gravity,
    ``NAME_equilibrium``, ``NAME_sdc_about`` and ``NAME_linearize``.

    Raises
    ------
    ParameterError
        When the number of inputs and of joint states disagree.
    """
    nu, joints, links = _step_layout(desc)
    if nu < 1 or len(joints) != nu:
        raise ParameterError(f"model {desc['name']!r}: {nu} inputs but joint states {joints}")
    rotors = {int(r) for r in desc.get("rotor_states", [])}
    encoders = [2 * j if 2 * j in rotors else i for j, i in enumerate(joints)]  # an elastic joint: theta_m
    has_gravity = bool((desc.get("features") or {}).get("gravity"))
    ns = int(desc["n_states"])
    return {
        "nu": nu,
        "d": desc,
        "prefix": desc["name"],
        "uprefix": desc["name"].upper(),
        "guard": desc["name"].upper() + "_H",
        "ns": ns,
        "state_names": desc["state_names"],
        "state_units": [desc["state_units"][s] for s in desc["state_names"]],
        "step_status": STEP_STATUS,
        "paper": _paper_settings(ns, encoders, links),
        "has_gravity": has_gravity,
        "joint_states": joints,
        "parametric": "parametric" in desc,
    }


def render_embedded_step(desc: dict) -> dict[str, str]:
    """``{NAME_sdre.h, NAME_sdre.c, NAME_care.h, NAME_care.c, NAME_chol.inc}`` for a C model that provides
    ``NAME_f(x, u[NU], xdot)`` and ``NAME_sdc(x, alpha, A, B[NS*NU])`` (see :func:`step_context`).
    ``NAME_chol.inc`` holds the Cholesky kernels ``NAME_sdre.c`` needs, for the model's C file to include."""
    env = environment()
    ctx = step_context(desc)
    name = desc["name"]
    files = {f"{name}_sdre.h": env.get_template("c/sdre.h.j2").render(**ctx),
             f"{name}_sdre.c": env.get_template("c/sdre.c.j2").render(**ctx),
             f"{name}_chol.inc": env.get_template("c/chol.c.j2").render(**ctx)}
    files.update(private_solver(name, desc["n_states"]))
    return files


def private_solver(name: str, ns: int) -> dict[str, str]:
    """The model's own copy of the certified CARE solver: ``{NAME_care.h: text, NAME_care.c: text}``.

    Every external identifier and type of ``flmgen/csrc/care.[ch]`` (``care_*``,
    ``CARE_*``, the include guard) is prefixed with the model name, the state
    dimension is fixed (``NAME_CARE_NMAX = NS``; the dense Lyapunov path ``NAME_CARE_KRON_NMAX`` kept only
    when NS is within it), and the extras are dropped
    (``NAME_CARE_MINIMAL``), so two models' headers can be included in one
    translation unit and two models linked into one program. ``NAME_sdre.c``
    includes ``NAME_care.c``; it is not compiled on its own.
    """
    upper = name.upper()
    csrc = resources.files("flmgen.csrc")
    template = environment().get_template("c/solver_copy.j2")
    # the dense Lyapunov path only where this model's order takes it (else its arrays would be dead weight)
    kron = int(re.search(r"#define CARE_KRON_NMAX (\d+)", csrc.joinpath("care.h").read_text()).group(1))
    kron = kron if ns <= kron else 0
    out = {}
    for src in SOLVER_SOURCES:
        text = csrc.joinpath(src).read_text()
        text = text.replace("FLMGEN_CARE_H", f"{upper}_CARE_H")
        text = text.replace('#include "care.h"', f'#include "{name}_care.h"')
        text = _CARE_LOWER.sub(f"{name}_care_", text)
        text = _CARE_UPPER.sub(f"{upper}_CARE_", text)
        # fixed in the header, not overridable: the workspace layout must match the compiled copy
        out[f"{name}_{src}"] = template.render(name=name, upper=upper, src=src, ns=ns, kron=kron,
                                                header=src.endswith(".h"), text=text)
    return out
