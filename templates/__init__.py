"""flmgen's code templates, grouped by target, and the one jinja2 environment that renders them.

``python/`` (the generated NumPy module), ``c/`` (the generated C model, its embedded SDRE step and
Cholesky kernel), ``fmu/`` (the FMI 2.0 wrapper of ``flmgen export-fmu``), ``paper/`` (the C
transcription of the paper's printed model). Templates only print: every expression, dimension and
index map is computed by the caller (:mod:`flmgen.derive.emit` for models, :mod:`flmgen.export.fmu`
for FMUs). Rendering is strict (``StrictUndefined``: a missing name is an error, never an empty
string) and keeps the trailing newline; the output is deterministic.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

import jinja2

#: the template folders whose files take part in a derivation (their text is in the generator fingerprint)
DERIVATION_FOLDERS = ("python", "c")


@lru_cache(maxsize=1)
def environment() -> jinja2.Environment:
    """The one jinja2 environment of flmgen (templates by path, e.g. ``"c/model.c.j2"``)."""
    root = resources.files("flmgen.templates")
    return jinja2.Environment(
        loader=jinja2.FunctionLoader(lambda name: root.joinpath(name).read_text()),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )


def render(template: str, **context) -> str:
    """*template* (a path below this package) rendered with *context*."""
    return environment().get_template(template).render(**context)
