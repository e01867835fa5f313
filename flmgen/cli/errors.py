"""How the command line reports errors: one place, imported by every subcommand module.

Library errors (:class:`flmgen.errors.FlmgenError`) become a one-line
``error: ...`` on stderr and exit status 2; a run that stopped early after writing
its rows up to the stop exits with :data:`EXIT_INCOMPLETE` (3). Any other exception is a bug: it
becomes one line ``internal error: ...`` and exit status 1, with the full
traceback only when ``FLMGEN_DEBUG=1`` is set. No path ends in a bare
traceback.
"""

from __future__ import annotations

import functools
import os
import sys
import traceback

import click

from flmgen.errors import FlmgenError

#: exit status of a library (user) error
EXIT_USER = 2
#: exit status of an unexpected internal error
EXIT_INTERNAL = 1
#: exit status of a run that stopped before its end (the state left the model's validity region,
#: diverged, or could not make progress) after its rows up to the stop were written, marked incomplete
EXIT_INCOMPLETE = 3
#: exit status when stdout's reader closed the pipe (128 + SIGPIPE, as a shell reports it)
EXIT_BROKEN_PIPE = 141


def library_errors(func):
    """Run *func*; turn a :class:`FlmgenError` into ``error: ...`` (exit 2), anything else into
    ``internal error: ...`` (exit 1)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except FlmgenError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(EXIT_USER)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException, SystemExit):
            raise
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(130)
        except BrokenPipeError:  # the reader of stdout went away (``flmgen ... | head``): stop quietly, as SIGPIPE
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit's flush
            sys.exit(EXIT_BROKEN_PIPE)
        except Exception as exc:  # noqa: BLE001 - the one place that catches everything
            if os.environ.get("FLMGEN_DEBUG") == "1":
                traceback.print_exc()
            first = str(exc).splitlines()[0] if str(exc) else ""
            click.echo(f"internal error: {type(exc).__name__}: {first} "
                       "(a bug in flmgen; set FLMGEN_DEBUG=1 for the traceback)", err=True)
            sys.exit(EXIT_INTERNAL)

    return wrapper
