"""Code emission: model description -> files, through the one list of templates.

Every model folder holds the files of :data:`TARGETS` (rendered from :func:`flmgen.derive.emit.context.model_context`
and, for the embedded step, :func:`~flmgen.derive.emit.context.step_context`), the model's private copy of the
CARE solver (:func:`private_solver`), ``model.json`` and the ownership marker. Files are written into a temporary
folder beside the destination and moved into place only when all of them rendered
(:func:`write_atomically`), so a failure never leaves a half-written model.
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

from flmgen.atomic import MARKER, atomic_folder, marker_text
from flmgen.derive.description.schema import dumps
from flmgen.derive.emit.context import model_context, step_context
from flmgen.templates import environment

#: (template, output file pattern, context) of every model: "model" (:func:`model_context`) or "step"
#: (:func:`step_context`).
TARGETS: tuple[tuple[str, str, str], ...] = (
    ("python/model.py.j2", "{name}.py", "model"),
    ("c/model.h.j2", "{name}.h", "model"),
    ("c/model.c.j2", "{name}.c", "model"),
    ("c/sdre.h.j2", "{name}_sdre.h", "step"),
    ("c/sdre.c.j2", "{name}_sdre.c", "step"),
)
#: Solver sources of flmgen/csrc from which every model gets its own private,
#: prefixed copy (``NAME_care.h``, ``NAME_care.c``, see :func:`private_solver`).
SOLVER_SOURCES: tuple[str, ...] = ("care.h", "care.c")

_CARE_LOWER = re.compile(r"\bcare_")
_CARE_UPPER = re.compile(r"\bCARE_")


def render(desc: dict) -> dict[str, str]:
    """Every file of the model folder of *desc*: {file name: text}."""
    env = environment()
    contexts = {"model": model_context(desc), "step": step_context(desc)}
    files = {"model.json": dumps(desc)}
    for template, pattern, which in TARGETS:
        files[pattern.format(name=desc["name"])] = env.get_template(template).render(**contexts[which])
    files.update(private_solver(desc["name"], desc["n_states"]))
    files[MARKER] = marker_text("flmgen derive")  # ownership marker (flmgen.atomic), deterministic
    return files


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
    dimension is fixed (``NAME_CARE_NMAX = NS``) and the extras are dropped
    (``NAME_CARE_MINIMAL``), so two models' headers can be included in one
    translation unit and two models linked into one program. ``NAME_sdre.c``
    includes ``NAME_care.c``; it is not compiled on its own.
    """
    upper = name.upper()
    csrc = resources.files("flmgen.csrc")
    template = environment().get_template("c/solver_copy.j2")
    out = {}
    for src in SOLVER_SOURCES:
        text = csrc.joinpath(src).read_text()
        text = text.replace("FLMGEN_CARE_H", f"{upper}_CARE_H")
        text = text.replace('#include "care.h"', f'#include "{name}_care.h"')
        text = _CARE_LOWER.sub(f"{name}_care_", text)
        text = _CARE_UPPER.sub(f"{upper}_CARE_", text)
        # fixed in the header, not overridable: the workspace layout must match the compiled copy
        out[f"{name}_{src}"] = template.render(name=name, upper=upper, src=src, ns=ns, header=src.endswith(".h"),
                                                text=text)
    return out


def write_atomically(files: dict[str, str], dest: Path) -> list[Path]:
    """Write *files* into folder *dest*, replacing it whole, never half-written."""
    dest = Path(dest)
    with atomic_folder(dest, "flmgen derive") as tmp:
        for name, text in sorted(files.items()):
            with open(tmp / name, "w", newline="\n") as fh:
                fh.write(text)
    return [dest / name for name in sorted(files)]
