"""``flmgen export-fmu``: a thin wrapper over :func:`flmgen.export.fmu.export_fmu` (see that module for the FMU's contents)."""

from __future__ import annotations

import click

from flmgen.cli.errors import library_errors


@click.command("export-fmu")
@click.option("--model", "model", default="flm2", show_default=True,
              help="Model name (looked up like `flmgen simulate --model`) or generated folder.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=".", show_default=True,
              help="Folder of the archive (NAME.fmu, or NAME_closed_loop.fmu with --controller).")
@click.option("--controller", is_flag=True,
              help="Export the SDRE closed loop (Co-Simulation; inputs the joint references, theta_ref for one "
                   "link) instead of the plant.")
@click.option("--control-rate", "control_rate", type=float, default=None,
              help="Control rate of the closed loop, Hz (default 10000; --controller only).")
@click.option("--filter", "filt", type=click.Choice(["hub", "full"]), default=None,
              help="Close the loop on the SDRE Kalman estimate (the joint angles, or also every modal displacement "
                   "measured, noise free; --controller only).")
@library_errors
def export_fmu(model, out_dir, controller, control_rate, filt):
    """Write an FMI 2.0 FMU of a generated model (Model Exchange + Co-Simulation), or of its SDRE closed loop.

    Inputs are the joint torques (INPUT_NAMES), outputs y and the tip deflection of every link.

    The archive holds modelDescription.xml, binaries/<platform>/ built with the
    local C compiler, and sources/ (the generated C, the FMI wrapper and the
    FMI 2.0 headers from fmpy: pip install fmpy).
    """
    from flmgen.errors import ParameterError
    from flmgen.export.fmu import CONTROL_RATE_HZ
    from flmgen.export.fmu import export_fmu as export

    if not controller and control_rate is not None:
        raise ParameterError("--control-rate needs --controller (the plant FMU has no controller)")
    path = export(model, out_dir, controller=controller,
                  control_rate=CONTROL_RATE_HZ if control_rate is None else control_rate, filter=filt)
    click.echo(str(path))
