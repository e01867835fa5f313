"""``flmgen animate`` (the arm of a recorded run, as GIF or MP4) and ``flmgen modes`` (mode-shape figure)."""

from __future__ import annotations

from pathlib import Path

import click

from flmgen.cli.errors import library_errors


@click.command()
@click.argument("results_dir", type=click.Path(path_type=Path))
@click.option("--case", default="sdre", show_default=True, type=click.Choice(["sdre", "kf-hub", "kf-full"]),
              help="Which case of the run to draw.")
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="FILE.gif (Pillow) or FILE.mp4 (needs ffmpeg on the PATH). "
                   "[default: RESULTS_DIR/animation-CASE.gif]")
@click.option("--model", "model_name", default=None,
              help="Draw with this model (name, folder) instead of the run's (the folder recorded in "
                   "metrics.json; refused when the model there was re-derived since the run).")
@click.option("--force", is_flag=True,
              help="Overwrite --out even if flmgen did not write it (flmgen's own images are replaced anyway).")
@click.option("--exaggerate", type=float, default=None,
              help="Factor on the drawn deflection (1 = true scale). [default: a round factor that makes "
                   "the first mode visible; printed on the frame]")
@click.option("--fps", type=float, default=20.0, show_default=True,
              help="Frames per second of playback (GIF timing is exact when fps divides 100).")
@click.option("--speed", type=float, default=1.0, show_default=True,
              help="Simulated seconds per second of playback (frame k shows t = start + k * speed / fps).")
@click.option("--start", type=float, default=None, help="First frame time (s). [default: the run's start]")
@click.option("--duration", type=float, default=None, help="Simulated time to show (s). [default: to the end]")
@click.option("--points", "n_points", type=int, default=61, show_default=True,
              help="Points along each link.")
@click.option("--dpi", type=int, default=100, show_default=True,
              help="Resolution, 20..400 (the frame is 7.2 x 4.5 in).")
@library_errors
def animate(results_dir, case, out, model_name, force, exaggerate, fps, speed, start, duration, n_points, dpi):
    """Draw the deforming arm of a `flmgen simulate` run, frame by frame, into a GIF or MP4.

    Shows the hub, every deformed link and the joints, the tip's trace, the rigid arm at the
    reference joint angles with its target tip, the time and one torque line per joint; the
    deflection is exaggerated by a printed factor.
    """
    from flmgen.plots.animate import animate as run

    path, clip, notes = run(results_dir, case=case, out=out, model_name=model_name, fps=fps, speed=speed,
                            start=start, duration=duration, exaggerate=exaggerate, n_points=n_points, dpi=dpi,
                            force=force)
    for note in notes:
        click.echo(f"warning: {note}", err=True)
    click.echo(f"wrote {path}: {len(clip.times)} frames, t = {clip.times[0]:g}..{clip.times[-1]:g} s, "
               f"{clip.fps:g} fps, speed x {clip.speed:g}, deflection x {clip.exaggerate:g}")


@click.command()
@click.option("--model", "model_names", multiple=True, default=("flm2", "flm2_hub"), show_default=True,
              help="Generated model (name or folder); repeat for several (one row each).")
@click.option("--out", type=click.Path(path_type=Path), default=Path("results/modes.png"), show_default=True,
              help="PNG file to write.")
@click.option("--force", is_flag=True,
              help="Overwrite --out even if flmgen did not write it (flmgen's own images are replaced anyway).")
@click.option("--no-rigid", is_flag=True, help="Leave out the rigid-body mode (0 Hz; with gravity the pendulum modes).")
@library_errors
def modes(model_names, out, force, no_rigid):
    """Plot the assumed mode shapes and the linearised system's modes, and print their frequencies.

    Every link's assumed shapes along the arm and the modes of the straight arm at rest (one
    rigid-body mode per free joint; with gravity the arm hanging at rest, one pendulum mode per joint).
    """
    from flmgen.model.loader import load_model
    from flmgen.plots.mode_plot import frequency_table, plot_modes

    models = [load_model(name) for name in model_names]
    path = plot_modes(models, out, show_rigid=not no_rigid, force=force)
    click.echo(frequency_table(models))
    click.echo(f"wrote {path}")
