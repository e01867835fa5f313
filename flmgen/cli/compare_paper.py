"""``flmgen compare-paper``: the Section 6 scenario on the printed and on a derived model."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from flmgen.cli.errors import library_errors


@click.command("compare-paper")
@click.option("--model", "derived", default="flm2", show_default=True,
              help="The derived model to compare the paper's printed model with.")
@click.option("--case", default="all", show_default=True,
              type=click.Choice(["sdre", "kf-hub", "kf-full", "all"]), help="Which case(s) to run.")
@click.option("--duration", default=8.0, show_default=True, type=float, help="Simulated time (s).")
@click.option("--backend", default="numpy", show_default=True, type=click.Choice(["numpy", "c"]),
              help="Model backend of both models (the paper preset's 'c' is its C transcription); with --solver "
                   "fast, 'c' runs every case in the compiled closed loop, as `flmgen simulate` does.")
@click.option("--solver", default="auto", show_default=True, type=click.Choice(["auto", "scipy", "fast"]),
              help="CARE solver (auto: the C solver if it builds, else scipy).")
@click.option("--out", default="results/paper-vs-derived", show_default=True, type=click.Path(path_type=Path),
              help="Output folder.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--quiet", "-q", is_flag=True, help="No progress messages.")
@library_errors
def compare_paper(derived: str, case: str, duration: float, backend: str, solver: str, out: Path, no_figures: bool,
                  quiet: bool) -> None:
    """Run the paper's scenario on the 'paper' preset and on a derived model, side by side.

    Writes overlaid figures (cmp_<case>.png), metrics.json / metrics.txt and each
    model's CSVs into --out, and prints the metrics table.
    """
    from flmgen.atomic import check_destination

    check_destination(out, "flmgen compare-paper")  # before any simulation (flmgen.atomic)
    from flmgen.paper.compare import format_comparison, run_comparison, write_comparison
    from flmgen.sim.scenario import Scenario, expand_cases

    _seen: set = set()

    def progress(name, c, frac):
        if (name, c) not in _seen:
            _seen.add((name, c))
            click.echo(f"running {c} on {name} ...", err=True)

    scenario = Scenario(duration=duration, solver=solver)
    models, runs = run_comparison(("paper", derived), expand_cases(case), scenario, None if quiet else progress,
                                  backend=backend)
    metrics = write_comparison(models, runs, scenario, out, figures=not no_figures)
    click.echo(format_comparison(metrics))
    click.echo(f"wrote {out}", file=sys.stdout)
