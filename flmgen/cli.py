"""The ``flmgen`` command line: click parses, the library works.

Library errors (:class:`flmgen.errors.FlmgenError`) become a one-line message on
stderr and exit status 2; click's own usage errors also exit with 2.
"""

from __future__ import annotations

import functools
import sys

import click

from flmgen.errors import FlmgenError


def library_errors(func):
    """Turn a :class:`FlmgenError` raised by *func* into ``error: ...`` and exit 2."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except FlmgenError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(2)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="flmgen")
def main() -> None:
    """Derive flexible-link manipulator models and run SDRE control on them."""


# --- subcommands -----------------------------------------------------------
# Each lives in its own module; register it here with one line.
from flmgen.derive_cli import check, derive  # noqa: E402

main.add_command(derive)
main.add_command(check)

from flmgen.paper.audit_cli import audit_paper  # noqa: E402
main.add_command(audit_paper)

from flmgen.simulate_cli import simulate  # noqa: E402
main.add_command(simulate)

from flmgen.paper.compare_cli import compare_paper  # noqa: E402
main.add_command(compare_paper)
