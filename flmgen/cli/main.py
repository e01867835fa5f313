"""The ``flmgen`` command line: click parses, the library works.

Every subcommand lives in its own module and reports errors through
:mod:`flmgen.cli.errors` (library errors: one line and exit status 2; click's
own usage errors also exit with 2; anything else one ``internal error:`` line
and exit status 1). Imports go one way: this module imports the subcommands,
never the reverse.
"""

from __future__ import annotations

import click

from flmgen.cli.animate import animate, modes
from flmgen.cli.audit_paper import audit_paper
from flmgen.cli.compare_paper import compare_paper
from flmgen.cli.derive import check, derive
from flmgen.cli.export import export_fmu
from flmgen.cli.simulate import simulate
from flmgen.cli.sweep import sweep


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="flmgen")
def main() -> None:
    """Derive flexible-link manipulator models and run SDRE control on them."""


# Register each subcommand with one line.
for _command in (derive, check, simulate, audit_paper, compare_paper, animate, modes, export_fmu,
                 sweep):
    main.add_command(_command)
