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
    """A closed-loop run diverged or could not proceed.

    Parameters
    ----------
    message : str
    partial : flmgen.sim.loops.Run, optional
        The rows a loop recorded up to the stop (``None`` when there were none);
        ``flmgen simulate`` writes them, marked incomplete in ``metrics.json``.
    """

    def __init__(self, message: str = "", partial=None):
        super().__init__(message)
        self.partial = partial


class ModelValidityError(SimulationError):
    """The state left the model's validity region: the mass matrix M(q) is not positive
    definite there (its Cholesky factorisation broke down or a pivot fell below the stated
    relative tolerance), so the model's equations of motion do not hold.

    Parameters
    ----------
    message : str
    state : ndarray (n_states,), optional
        The state at which M(q) failed.
    t : float, optional
        The simulated time (s), when a loop knows it.
    """

    def __init__(self, message: str = "", state=None, t: float | None = None, partial=None):
        super().__init__(message, partial)
        self.state = state
        self.t = t


class RiccatiError(FlmgenError, ArithmeticError):
    """A Riccati equation has no stabilising solution or the solver failed."""


class CompilerError(FlmgenError, OSError):
    """No usable C compiler, or the generated C failed to build."""


class DependencyError(FlmgenError, ImportError):
    """An optional dependency a command needs (e.g. dask.distributed for ``flmgen sweep``) is not installed."""
