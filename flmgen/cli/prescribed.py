"""``flmgen simulate --motion PROFILE``: the joint motion prescribed, the elastic response and the torques.

The controller's options of ``flmgen simulate`` do not apply to a prescribed motion; given on the command
line together with ``--motion`` they are refused (exit 2) before anything runs. The profile (or CSV) is
parsed, the output folder checked and the model loaded before the run, so a bad profile writes nothing.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from flmgen.cli.errors import EXIT_INCOMPLETE
from flmgen.errors import ParameterError, SimulationError

#: the ``flmgen simulate`` options that apply to a prescribed motion (every other one is refused with it)
MOTION_OPTIONS = ("model_name", "backend", "duration", "out", "record_rate", "no_figures", "quiet", "motion")


def refuse_controller_options(ctx: click.Context) -> None:
    """Raise :class:`ParameterError` naming the controller options given on the command line with --motion."""
    given = [p for p in ctx.command.params
             if p.name not in MOTION_OPTIONS
             and ctx.get_parameter_source(p.name) == click.core.ParameterSource.COMMANDLINE]
    if given:
        names = ", ".join(p.opts[0] for p in given)
        raise ParameterError(f"--motion prescribes the joint motion (no controller runs), so {names} cannot "
                             "be given with it; the options of a prescribed run are --model, --backend, --duration, "
                             "--record-rate, --out, --no-figures, --quiet")


def run_motion(model_name: str, backend: str, motion_text: str, duration: float, record_rate: float,
               out: Path, figures: bool, quiet: bool) -> None:
    """Run the prescribed motion and write its folder (:mod:`flmgen.sim.prescribed_out`); exit 3 when the run
    stopped early (the rows up to the stop written)."""
    from flmgen.atomic import check_destination
    from flmgen.model.loader import load_model
    from flmgen.model.validity import first_large_deflection, large_deflection_warning
    from flmgen.sim.motion import parse_motion
    from flmgen.sim.prescribed import prescribed
    from flmgen.sim.prescribed_out import write_prescribed

    if not (record_rate > 0.0 and record_rate <= 1e6):
        raise ParameterError(f"--record-rate must be > 0 and at most 1e6 Hz, got {record_rate:g}")
    dt = 1.0 / record_rate
    check_destination(out, "flmgen simulate")
    model = load_model(model_name, backend=backend)
    model.require_inputs("a prescribed joint motion")
    motion = parse_motion(motion_text, len(model.layout.joint_states))
    if not quiet:
        click.echo(f"prescribed motion {motion.text} on {model.name} for {duration:g} s ...", err=True)
    stopped = None
    try:
        run = prescribed(model, motion, duration, dt)
    except SimulationError as exc:
        if exc.partial is None:
            raise
        run, stopped = exc.partial, exc
    large = first_large_deflection(model, run.t, run.x)
    if large is not None:
        click.echo(f"warning: {large_deflection_warning('prescribed', *large)}", err=True)
    doc = write_prescribed(model, run, out, duration, dt, figures=figures, stopped=stopped)
    tips = ", ".join(f"{v:.4g}" for v in doc["peak_tip_deflection_m"])
    torques = ", ".join(f"{v:.4g}" for v in doc["peak_torque_Nm"])
    click.echo(f"peak |tip deflection| {tips} m, peak |torque| {torques} N m")
    click.echo(f"wrote prescribed.csv, run.json{'' if not figures else ' and prescribed.png'} to {out}")
    if stopped is not None:
        click.echo(f"error: {stopped}", err=True)
        click.echo(f"the rows up to t = {run.t[-1]:.4g} s are in {out} (marked incomplete in run.json)", err=True)
        sys.exit(EXIT_INCOMPLETE)
