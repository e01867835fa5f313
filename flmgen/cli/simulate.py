"""``flmgen simulate``: run the paper's Section 6 scenario and write CSV, metrics and figures; with ``--motion``
the joint motion prescribed instead (:mod:`flmgen.cli.prescribed`)."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import click

from flmgen.cli.errors import EXIT_INCOMPLETE, library_errors
from flmgen.cli.prescribed import refuse_controller_options, run_motion
from flmgen.errors import SimulationError


@click.command()
@click.option("--model", "model_name", default="flm2", show_default=True,
              help="Generated model: a name under generated/ (or $FLMGEN_GENERATED), a folder path, or 'paper'.")
@click.option("--backend", default="numpy", show_default=True, type=click.Choice(["numpy", "c"]),
              help="Model backend; with --solver fast, 'c' runs the whole closed loop in compiled code.")
@click.option("--case", default="all", show_default=True,
              type=click.Choice(["sdre", "kf-hub", "kf-full", "all"]), help="Which case(s) to run.")
@click.option("--duration", default=8.0, show_default=True, type=float, help="Simulated time (s), finite, at most 1e6.")
@click.option("--reference", default="1.57", show_default=True, metavar="RAD[,RAD...]",
              help="Joint-angle step (rad), finite, abs(step) <= 100; one step per joint, comma-separated "
                   "(e.g. 1.57,-0.785).")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of the simulated noise (>= 0).")
@click.option("--out", default=None, type=click.Path(path_type=Path),
              help="Output folder, replaced whole (flmgen marks its folders; a non-empty folder without the mark is "
                   "refused)  [default: results/<model name>]")
@click.option("--loop", default="auto", show_default=True, type=click.Choice(["auto", "sampled", "continuous"]),
              help="auto: continuous for sdre, sampled (noisy sensors) for the filter cases.")
@click.option("--control-rate", default=10000.0, show_default=True, type=float,
              help="Sampled loop rate (Hz, at most 1e7); below ~5 kHz the paper's weights make the loop diverge.")
@click.option("--substeps", default=1, show_default=True, type=int, help="RK4 steps per control sample (1..1000).")
@click.option("--record-rate", default=500.0, show_default=True, type=float, help="Rate of the CSV rows (Hz, at most the control rate).")
@click.option("--weights-on", default="error", show_default=True, type=click.Choice(["error", "state"]),
              help="Evaluate Section 6.1's Q(x) on the tracking error or on the state.")
@click.option("--weights", "weights_file", default=None, type=click.Path(path_type=Path, dir_okay=False),
              help="TOML file with a [weights] table: r, on, q0, q2 (Q(z) = diag(q0 + q2 z^2)). Without it (and "
                   "without --weights-r/-q0/-q2) the weights are the paper's Section 6.1: q0 = 1, q2 = 10 "
                   "(angles, rates) and 100 (modal displacements), R = 2, whatever the model.")
@click.option("--weights-r", type=float, default=None,
              help="R (> 0, in 1/(N m)^2, or 1/V^2 for a motor's voltage); overrides the file. [default: 2]")
@click.option("--weights-q0", default=None, metavar="LIST",
              help="q0: one value per state ('1,1,1,1,1,1') or 'name=value,...'; overrides the file.")
@click.option("--weights-q2", default=None, metavar="LIST",
              help="q2: one value per state or 'name=value,...' (e.g. 'delta1=400'); overrides the file.")
@click.option("--solver", default="auto", show_default=True, type=click.Choice(["auto", "scipy", "fast"]),
              help="CARE solver (auto: the C solver, a solve it cannot certify retried with scipy; scipy alone without a C compiler).")
@click.option("--fallback", default="hold", show_default=True, type=click.Choice(["hold", "regularize", "raise"]),
              help="What to do when a CARE has no valid stabilising solution.")
@click.option("--limit", type=float, default=None, metavar="U_MAX",
              help="Saturate every input at abs(u_i) <= U_MAX, in the input's unit (N m for a joint torque, V for a "
                   "motor's armature voltage); default none (the paper has none).")
@click.option("--motion", default=None, metavar="PROFILE",
              help="Prescribe the joint motion instead of running the controller: spinup:rate=OMEGA,ramp=T (Kane, "
                   "Ryan and Banerjee's spin-up), step:angle=A[,rise=T] (cycloidal rest-to-rest), or csv:PATH (t and "
                   "one angle per joint, splined); a value per joint joined by '/'. Writes prescribed.csv (t, "
                   "states, torques), run.json and prescribed.png, by default into results/<model name>-prescribed.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--quiet", "-q", is_flag=True, help="No progress output.")
@library_errors
def simulate(model_name, backend, case, duration, reference, seed, out, loop, control_rate, substeps, record_rate,
             weights_on, weights_file, weights_r, weights_q0, weights_q2, solver, fallback, limit, motion, no_figures,
             quiet):
    """Run the paper's scenario (hub step, SDRE with/without Kalman filter) on a model.

    Writes <case>.csv, metrics.json and PNG figures (paper Figures 2-8) into --out
    (default results/<model name>) and prints a table of the metrics. Progress
    goes to stderr: a bar on a terminal, otherwise one line per case (and per
    10 % of a case that runs longer than a few seconds).

    With --motion the joint angles follow the profile, the elastic coordinates are
    integrated under it and the joint torques that produce it are recorded.
    """
    from flmgen.atomic import check_destination

    if motion is not None:
        refuse_controller_options(click.get_current_context())
        out = out if out is not None else Path(f"{default_out(model_name)}-prescribed")
        run_motion(model_name, backend, motion, duration, record_rate, out, not no_figures, quiet)
        return
    out = out if out is not None else default_out(model_name)
    check_destination(out, "flmgen simulate")  # before any simulation (flmgen.atomic)
    from flmgen.model.loader import load_model
    from flmgen.model.validity import first_large_deflection, large_deflection_warning
    from flmgen.sim.loops import LoopOptions
    from flmgen.sim.scenario import Scenario, expand_cases, format_table, run_scenario, write_outputs

    cases = expand_cases(case)
    options = LoopOptions(control_rate_hz=control_rate, substeps=substeps, record_rate_hz=record_rate, u_max=limit)
    model = load_model(model_name, backend=backend)
    model.require_inputs("flmgen simulate (SDRE control)")
    weights = _weights(model, weights_on, weights_file, weights_r, weights_q0, weights_q2)
    scenario = Scenario(reference=parse_reference(reference), duration=duration, seed=seed, weights_on=weights_on,
                        solver=solver, fallback=fallback, loop=loop, options=options, weights=weights)
    scenario.reference_for(model)  # one angle per joint, before any run
    tty = not quiet and sys.stderr.isatty()
    bar_cm = (click.progressbar(length=1000 * len(cases), label="simulating", file=sys.stderr, show_eta=True,
                                item_show_func=lambda c: c) if tty else contextlib.nullcontext())
    runs, stopped = {}, {}
    with bar_cm as bar:
        line = LineProgress(cases) if not quiet and not tty else None
        progress = _bar_progress(bar, cases) if tty else line
        for c in cases:
            if line is not None:
                line.start(c)
            try:
                runs.update(run_scenario(model, (c,), scenario, progress))
            except SimulationError as exc:
                if exc.partial is None:
                    raise
                runs[c], stopped[c] = exc.partial, exc
                break
    for c, run in runs.items():
        large = first_large_deflection(model, run.t, run.x)
        if large is not None:
            click.echo(f"warning: {large_deflection_warning(c, *large)}", err=True)
            break
    if not quiet and not no_figures and not sys.stderr.isatty():
        click.echo("writing CSV, metrics and figures ...", err=True)
    metrics = write_outputs(model, runs, scenario, out, figures=not no_figures, stopped=stopped)
    click.echo(format_table(metrics))
    click.echo(f"wrote {', '.join(f'{c}.csv' for c in runs)}, metrics.json"
               f"{'' if no_figures else ' and figures'} to {out}")
    for c, exc in stopped.items():
        click.echo(f"error: {exc}", err=True)
        click.echo(f"the rows of case {c} up to t = {runs[c].t[-1]:.4g} s are in {out} (marked incomplete in "
                   "metrics.json)", err=True)
        sys.exit(EXIT_INCOMPLETE)


def _bar_progress(bar, cases):
    """``progress(case, fraction)`` moving a click progress bar over *cases*."""
    order = {k: i for i, k in enumerate(cases)}
    done = {"n": 0}

    def progress(c, frac):
        target = int(1000 * (order[c] + frac))
        if target > done["n"]:
            bar.update(target - done["n"], current_item=c)
            done["n"] = target

    return progress


def parse_reference(text: str) -> float | tuple[float, ...]:
    """``--reference``: one number (a float) or comma-separated numbers (a tuple, one per joint).

    Raises
    ------
    ParameterError
        Naming ``--reference`` when an entry is not a number (range checks: :class:`flmgen.sim.scenario.Scenario`).
    """
    from flmgen.errors import ParameterError

    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise ParameterError(f"reference (--reference) must be a number or comma-separated numbers (one per "
                             f"joint), got {text!r}") from None
    return values[0] if len(values) == 1 else values


def default_out(model_name: str) -> Path:
    """``results/<model name>``: the last component of a model folder path, or the name itself."""
    name = Path(str(model_name)).name or "model"
    return Path("results") / name


def _weights(model, weights_on, weights_file, weights_r, weights_q0, weights_q2):
    """The SDRE weights: Section 6.1 < --weights FILE < --weights-r/-q0/-q2 (None = Section 6.1 as is)."""
    from flmgen.control.design import paper_weights
    from flmgen.control.weights_file import load_weights, parse_vector_option, weights_from_mapping

    if weights_file is None and weights_r is None and weights_q0 is None and weights_q2 is None:
        return None
    base = paper_weights(model.layout, on=weights_on)
    names = model.state_names
    w = load_weights(weights_file, names, base) if weights_file is not None else base
    if click.get_current_context().get_parameter_source("weights_on") == click.core.ParameterSource.COMMANDLINE:
        w = weights_from_mapping({"on": weights_on}, names, w, source="--weights-on")
    overrides = {}
    if weights_r is not None:
        overrides["r"] = weights_r
    if weights_q0 is not None:
        overrides["q0"] = parse_vector_option(weights_q0, "--weights-q0")
    if weights_q2 is not None:
        overrides["q2"] = parse_vector_option(weights_q2, "--weights-q2")
    return weights_from_mapping(overrides, names, w, source="command line") if overrides else w


class LineProgress:
    """Progress for a pipe or a log: a line when a case starts and ends, and every 10 % of a
    case once it has run for :attr:`LONG_S` seconds."""

    LONG_S = 3.0

    def __init__(self, cases, echo=None):
        self.cases = tuple(cases)
        self.echo = echo or (lambda msg: click.echo(msg, err=True))
        self.case = None
        self.t0 = 0.0
        self.tenth = 0

    def start(self, case):
        """Announce *case* (called before it runs)."""
        import time

        self.case, self.t0, self.tenth = case, time.perf_counter(), 0
        self.echo(f"simulating {case} ({self.cases.index(case) + 1}/{len(self.cases)}) ...")

    def __call__(self, case, frac):
        import time

        if case != self.case:
            self.start(case)
        elapsed = time.perf_counter() - self.t0
        if frac >= 1.0:
            if self.tenth < 10:
                self.echo(f"  {case} done in {elapsed:.1f} s")
            self.tenth = 10
            return
        tenth = int(frac * 10)
        if tenth > self.tenth:
            self.tenth = tenth
            if elapsed >= self.LONG_S:
                self.echo(f"  {case}: {10 * tenth} % after {elapsed:.0f} s")
