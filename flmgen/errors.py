"""The flmgen error hierarchy, in one module.

Every error the library raises on purpose derives from :class:`FlmgenError`;
the CLI turns these into a one-line message and exit status 2. Each class also
derives from the matching built-in, so ``except ValueError`` keeps working for
callers that do not know flmgen.
"""


class FlmgenError(Exception):
    """Base class of all flmgen errors."""


class ParameterError(FlmgenError, ValueError):
    """A beam / hub parameter (or parameter file) is missing, misspelt or invalid."""


class DerivationError(FlmgenError, RuntimeError):
    """The symbolic pipeline failed a check (e.g. the SDC identity proof)."""


class ModelError(FlmgenError, LookupError):
    """A generated model cannot be found, loaded or is inconsistent."""


class SimulationError(FlmgenError, RuntimeError):
    """A closed-loop run diverged or could not proceed."""


class RiccatiError(FlmgenError, ArithmeticError):
    """A Riccati equation has no stabilising solution or the solver failed."""


class CompilerError(FlmgenError, OSError):
    """No usable C compiler, or the generated C failed to build."""


class DependencyError(FlmgenError, ImportError):
    """An optional dependency a command needs (e.g. dask.distributed for ``flmgen sweep``) is not installed."""
