"""The ``flmgen`` command line: click parses, the library works.

Every subcommand lives in its own module and reports errors through
:mod:`flmgen.clierrors` (library errors: one line and exit status 2; click's
own usage errors also exit with 2; anything else one ``internal error:`` line
and exit status 1). Imports go one way: this module imports the subcommands,
never the reverse.
"""

from __future__ import annotations

import click

from flmgen.animate_cli import animate, modes
from flmgen.derive_cli import check, derive
from flmgen.export_cli import export_fmu
from flmgen.paper.audit_cli import audit_paper
from flmgen.paper.compare_cli import compare_paper
from flmgen.simulate_cli import simulate
from flmgen.sweep_cli import sweep


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="flmgen")
def main() -> None:
    """Derive flexible-link manipulator models and run SDRE control on them."""


# Register each subcommand with one line.
for _command in (derive, check, simulate, audit_paper, compare_paper, animate, modes, export_fmu,
                 sweep):
    main.add_command(_command)
