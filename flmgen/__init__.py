"""flmgen: flexible-link manipulator dynamics, derived symbolically, emitted as code.

The runtime is kept light: importing :mod:`flmgen` does not import sympy. The
symbolic pipeline lives in the separate package :mod:`derive`.
"""

from flmgen.errors import (  # noqa: F401
    CompilerError,
    DerivationError,
    FlmgenError,
    ModelError,
    ModelValidityError,
    ParameterError,
    RiccatiError,
    SimulationError,
)

__version__ = "0.1.0"

import flmgen.paper  # noqa: F401,E402  (registers the "paper" preset: flmgen.model.presets)


def __getattr__(name):
    # Lazy so that ``import flmgen`` stays cheap (the CLI imports it first).
    if name == "load_model":
        from flmgen.model.loader import load_model

        return load_model
    if name == "prescribed":  # the joint motion prescribed: flmgen.sim.prescribed
        from flmgen.sim.prescribed import prescribed

        return prescribed
    raise AttributeError(f"module 'flmgen' has no attribute {name!r}")
