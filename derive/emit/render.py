"""Code emission: model description -> files, through the one list of templates.

Every model folder holds the files of :data:`TARGETS` (rendered from :func:`flmgen.derive.emit.context.model_context`
and, for the embedded step, :func:`~flmgen.derive.emit.step.step_context`), the model's private copy of the
CARE solver (:func:`flmgen.derive.emit.step.private_solver`), ``model.json`` and the ownership marker. Files are written into a temporary
folder beside the destination and moved into place only when all of them rendered
(:func:`write_atomically`), so a failure never leaves a half-written model.
"""

from __future__ import annotations

from pathlib import Path

from flmgen.atomic import MARKER, atomic_folder, marker_text
from flmgen.derive.description.schema import dumps
from flmgen.derive.emit.context import model_context
from flmgen.derive.emit.step import private_solver, step_context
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
def render(desc: dict) -> dict[str, str]:
    """Every file of the model folder of *desc*: {file name: text}.

    An arm without a free joint (every joint locked: a clamped arm) has no input: its folder holds the
    NumPy module and ``model.json`` only (the C model, its embedded step and solver copy take inputs)."""
    env = environment()
    inputs = int(desc["n_inputs"]) > 0
    contexts = {"model": model_context(desc), "step": step_context(desc) if inputs else None}
    files = {"model.json": dumps(desc)}
    for template, pattern, which in TARGETS if inputs else TARGETS[:1]:
        files[pattern.format(name=desc["name"])] = env.get_template(template).render(**contexts[which])
    if inputs:
        files.update(private_solver(desc["name"], desc["n_states"]))
    files[MARKER] = marker_text("flmgen derive")  # ownership marker (flmgen.atomic), deterministic
    return files


def write_atomically(files: dict[str, str], dest: Path) -> list[Path]:
    """Write *files* into folder *dest*, replacing it whole, never half-written."""
    dest = Path(dest)
    with atomic_folder(dest, "flmgen derive") as tmp:
        for name, text in sorted(files.items()):
            with open(tmp / name, "w", newline="\n") as fh:
                fh.write(text)
    return [dest / name for name in sorted(files)]
