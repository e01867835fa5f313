"""``flmgen simulate``: run the paper's Section 6 scenario and write CSV, metrics and figures."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from flmgen.clierrors import library_errors


@click.command()
@click.option("--model", "model_name", default="flm2", show_default=True,
              help="Generated model: a name under generated/ (or $FLMGEN_GENERATED), a folder path, or 'paper'.")
@click.option("--backend", default="numpy", show_default=True, type=click.Choice(["numpy", "c"]),
              help="Model backend; with --solver fast, 'c' runs the whole closed loop in compiled code.")
@click.option("--case", default="all", show_default=True,
              type=click.Choice(["sdre", "kf-hub", "kf-full", "all"]), help="Which case(s) to run.")
@click.option("--duration", default=8.0, show_default=True, type=float, help="Simulated time (s), finite, at most 1e6.")
@click.option("--reference", default=1.57, show_default=True, type=float, help="Hub-angle step (rad), finite, |step| <= 100.")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of the simulated noise (>= 0).")
@click.option("--out", default="results/paper-scenario", show_default=True, type=click.Path(path_type=Path),
              help="Output folder (replaced atomically).")
@click.option("--loop", default="auto", show_default=True, type=click.Choice(["auto", "sampled", "continuous"]),
              help="auto: continuous for sdre, sampled (noisy sensors) for the filter cases.")
@click.option("--control-rate", default=10000.0, show_default=True, type=float,
              help="Sampled loop rate (Hz, at most 1e7); below ~5 kHz the paper's weights make the loop diverge.")
@click.option("--substeps", default=1, show_default=True, type=int, help="RK4 steps per control sample (1..1000).")
@click.option("--record-rate", default=500.0, show_default=True, type=float, help="Rate of the CSV rows (Hz, at most the control rate).")
@click.option("--weights-on", default="error", show_default=True, type=click.Choice(["error", "state"]),
              help="Evaluate Section 6.1's Q(x) on the tracking error or on the state.")
@click.option("--solver", default="auto", show_default=True, type=click.Choice(["auto", "scipy", "fast"]),
              help="CARE solver (auto: the C solver if it builds, else scipy).")
@click.option("--fallback", default="hold", show_default=True, type=click.Choice(["hold", "regularize", "raise"]),
              help="What to do when a CARE has no valid stabilising solution.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
@library_errors
def simulate(model_name, backend, case, duration, reference, seed, out, loop, control_rate, substeps, record_rate,
             weights_on, solver, fallback, no_figures, quiet):
    """Run the paper's scenario (hub step, SDRE with/without Kalman filter) on a model.

    Writes <case>.csv, metrics.json and PNG figures (paper Figures 2-8) into --out
    and prints a table of the metrics.
    """
    from flmgen.atomic import check_destination

    check_destination(out, "flmgen simulate")  # before any simulation (flmgen.atomic)
    from flmgen.loops import LoopOptions
    from flmgen.model import load_model
    from flmgen.scenario import Scenario, expand_cases, format_table, run_scenario, write_outputs

    cases = expand_cases(case)
    options = LoopOptions(control_rate_hz=control_rate, substeps=substeps, record_rate_hz=record_rate)
    scenario = Scenario(reference=reference, duration=duration, seed=seed, weights_on=weights_on, solver=solver,
                        fallback=fallback, loop=loop, options=options)
    model = load_model(model_name, backend=backend)
    if quiet:
        runs = run_scenario(model, cases, scenario)
    else:
        total = 1000 * len(cases)
        with click.progressbar(length=total, label="simulating", file=sys.stderr, show_eta=True,
                               item_show_func=lambda c: c) as bar:
            done = {"n": 0}

            def progress(c, frac, _order=None):
                if _order is None:
                    _order = {k: i for i, k in enumerate(cases)}
                target = int(1000 * (_order[c] + frac))
                if target > done["n"]:
                    bar.update(target - done["n"], current_item=c)
                    done["n"] = target

            runs = run_scenario(model, cases, scenario, progress)
    metrics = write_outputs(model, runs, scenario, out, figures=not no_figures)
    click.echo(format_table(metrics))
    click.echo(f"wrote {', '.join(f'{c}.csv' for c in runs)}, metrics.json"
               f"{'' if no_figures else ' and figures'} to {out}")
