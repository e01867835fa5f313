"""``flmgen audit-paper``: audit the paper's printed model (see :mod:`flmgen.paper.audit`)."""

from __future__ import annotations

import json

import click

from flmgen.cli.errors import library_errors


@click.command("audit-paper")
@click.option("--json", "as_json", is_flag=True, help="Print the full audit as JSON.")
@click.option("--all", "show_all", is_flag=True, help="List every comparison, not only findings.")
@click.option("--transcription", type=click.Path(dir_okay=False), default=None,
              help="A transcription file (default: the packaged flmgen/paper/printed.toml).")
@click.option("--corrected", is_flag=True,
              help="Apply the transcription's labelled [[corrections]] first (see what they leave).")
@click.option("--no-derived", is_flag=True, help="Do not build the derived reference model (derive).")
@library_errors
def audit_paper(as_json: bool, show_all: bool, transcription: str | None, corrected: bool, no_derived: bool) -> None:
    """Check the paper's printed model against itself and against the derivation.

    Findings are printed values that differ from what another printed piece (or
    the derivation for Table 1) implies by more than the printed precision allows.
    """
    from flmgen.paper.audit import format_text, run_audit
    from flmgen.paper.transcription import load_transcription

    audit = run_audit(load_transcription(transcription, corrected=corrected), ref=None if no_derived else "derive")
    click.echo(json.dumps(audit.to_dict(), indent=2) if as_json else format_text(audit, show_all))
