"""The paper's printed model (:mod:`flmgen.paper.model`) as C, for the compiled closed loop.

The ``paper`` preset is a NumPy module with no generated folder, so
``--backend c --solver fast`` could not run it in :mod:`flmgen.sim.compiled_loop`.
:func:`compiled_paper_model` writes ``paper.c`` -- ``paper_f`` and
``paper_sdc`` with the signatures of a generated model's ``NAME_f`` /
``NAME_sdc`` -- and, rendered by the same templates as every generated model
(:func:`flmgen.derive.emit.step.render_embedded_step`), the embedded SDRE / filter
step ``paper_sdre.[ch]`` with its private solver, into a folder of the build
cache, and returns the ``paper`` model pointing at it with ``backend="c"``, so
:func:`flmgen.sim.scenario.run_case` runs it in the compiled loop on exactly the
step a generated model uses. Everything else (output, tip deflection, the
pointwise checks) stays the NumPy module's.

The C text is rendered from ``templates/paper/model.[ch].j2`` with the module's own constants
(printed with ``repr``, which round-trips every double), following ``_f_one`` and
``_sdc_one`` operation for operation; ``tests/flmgen/paper/test_paper_compiled.py``
checks it against the NumPy functions and the whole compiled loop against
the Python sampled loop. Like a generated model's, ``paper_f`` and ``paper_sdc``
return a status (``PAPER_MODEL_*``, the codes of a generated model,
:data:`flmgen.model.contract.MODEL_STATUS`): the inputs are checked, M(d) must pass the
pivot test of :data:`flmgen.model.contract.MASS_PIVOT_RTOL` (factorised with its constant
modal block first, whose pivots pass, the pivot of theta is the Schur complement s(d),
compared with m11(d)) and the outputs must be finite; otherwise every output is 0.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import flmgen
import flmgen.paper.model as pm
from flmgen.derive.emit.step import render_embedded_step
from flmgen.errors import ModelError
from flmgen.model.cbuild import cache_dir
from flmgen.model.contract import MASS_PIVOT_RTOL, MODEL_STATUS
from flmgen.templates import render


def c_source() -> str:
    """The C99 source of ``paper_f`` and ``paper_sdc`` (eq. 10 as printed), ``templates/paper/model.c.j2``."""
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
    return render("paper/model.c.j2", constants=[(key, repr(float(val))) for key, val in c.items()])


def header() -> str:
    """``paper.h``: the signatures, the ``PAPER_MODEL_*`` codes (those of a generated model) and the tolerance,
    ``templates/paper/model.h.j2``."""
    return render("paper/model.h.j2", status=MODEL_STATUS, mass_pivot_rtol=repr(MASS_PIVOT_RTOL))


def _description() -> dict:
    """The few description fields the embedded-step templates need (see flmgen.derive.emit.step.step_context)."""
    return {"name": "paper", "n_states": pm.N_STATES, "n_modes": pm.N_MODES, "n_coords": pm.N_COORDS,
            "n_inputs": 1, "joint_states": [0], "link_mode_states": [list(range(2, pm.N_STATES, 2))],
            "state_names": list(pm.STATE_NAMES), "state_units": dict(zip(pm.STATE_NAMES, pm.STATE_UNITS)),
            "input_hash": pm.SOURCE_HASH, "generator": {"name": "flmgen", "version": flmgen.__version__},
            "source": "flmgen.paper.model (the paper's eq. 10 as printed)"}


def source_files() -> dict[str, str]:
    """Every file of the compiled paper model: paper.[ch], the embedded step (rendered like a generated
    model's, :mod:`flmgen.derive.emit.step`) and model.json."""
    desc = _description()
    files = {"paper.c": c_source(), "paper.h": header(), "model.json": json.dumps(desc, sort_keys=True, indent=1) + "\n"}
    files.update(render_embedded_step(desc))
    return files


def source_folder() -> Path:
    """A build-cache folder holding the compiled paper model (written on first use, keyed by the sources' hash)."""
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
