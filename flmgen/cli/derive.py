"""``flmgen derive`` and ``flmgen check``: thin wrappers over :mod:`derive` and :mod:`flmgen.control.checks`."""

from __future__ import annotations

import json
import os
import time
import warnings

import click

from flmgen.atomic import check_destination
from flmgen.cli.errors import library_errors
from flmgen.derive.modes.shapes import validate_family
from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.limits import SHAPE_FAMILIES, ParameterWarning
from flmgen.derive.spec.names import default_name, validate_name
from flmgen.derive.spec.parse import load_arm, source_name
from flmgen.derive.spec.support import supported
from flmgen.errors import ParameterError


@click.command()
@click.option("--modes", "n_modes", type=int, default=2, show_default=True,
              help="Assumed modes of every link that does not give its own (0..12; 0: rigid).")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="Arm parameter TOML file, [beam] or [[link]] form (default: the paper's Table 1).")
@click.option("--shapes", type=click.Choice(SHAPE_FAMILIES), default="clamped-free", show_default=True,
              help="Assumed-mode family of every link without its own 'shapes' key (hub-exact: link 1; "
                   "links 2..n of a chain then get clamped-loaded).")
@click.option("--name", default=None,
              help="Model name, an identifier that shadows no Python module (default flm<N>, flm<N>_hub for "
                   "hub-exact, flm<N>_loaded for clamped-loaded, arm<n> for n links).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="generated", show_default=True,
              help="Output folder; the model goes to OUT/NAME/.")
@click.option("--from", "from_file", type=click.Path(dir_okay=False), default=None,
              help="Regenerate from a model's model.json (its arm, shapes, modes and name); "
                   "the model goes back to the folder that holds it unless --out is given.")
@click.option("--force", is_flag=True,
              help="Derive again even when model.json is up to date; with --from, also from a model.json whose "
                   "parameters were edited after it was derived.")
@click.option("--parametric", is_flag=True,
              help="Physical parameters as run-time arguments (defaults: --params), named by link (link1.length, "
                   "link2.youngs_modulus, payload.mass, ...); any number of links, clamped-free shapes; "
                   "default name flm<N>p.")
@click.option("--quiet", "-q", is_flag=True, help="Print only the files written.")
@library_errors
def derive(n_modes, params_file, shapes, name, out_dir, from_file, force, quiet, parametric):
    """Derive a model of an arm: its NumPy module, C module, embedded SDRE step and model.json.

    Writes OUT/NAME/ (the files: docs/guide/models.md) and prints the natural
    frequencies of the linearised model next to the exact hub-link ones (one link).
    """
    # the symbolic pipeline (sympy) is imported when a derivation runs: the other commands never load it
    from flmgen.derive.api import derive_model
    from flmgen.derive.regen import read_inputs

    t0 = time.perf_counter()
    inputs = None
    if from_file is not None:
        ctx = click.get_current_context()
        for opt in ("n_modes", "params_file", "shapes"):
            if ctx.get_parameter_source(opt) is not click.core.ParameterSource.DEFAULT:
                raise ParameterError(f"--from gives the parameters, shapes and modes; do not combine it with "
                                     f"--{opt.replace('_file', '').replace('n_', '').replace('_', '-')}")
        inputs = read_inputs(from_file, force, notice)
        arm, shapes = inputs["arm"], inputs["family"]
        if parametric and not inputs["parametric"] and name is None:
            # a parametric model made from a fixed one's description gets its own folder (flm<N>p)
            name = default_name(arm, shapes, True)
        name = name or inputs["name"]
        parametric = parametric or inputs["parametric"]
        if ctx.get_parameter_source("out_dir") is click.core.ParameterSource.DEFAULT:
            out_dir = inputs["out_dir"]
    else:
        shapes = validate_family(shapes)
        arm = reporting_warnings(load_arm, params_file, n_modes)
    supported(arm, shapes, parametric, None if inputs is not None else source_name(params_file))
    if name is None:
        name = default_name(arm, shapes, parametric)
    check_destination(os.path.join(out_dir, validate_name(name)), "flmgen derive")

    def progress(msg: str) -> None:
        if not quiet:
            click.echo(f"  [{time.perf_counter() - t0:6.2f} s] {msg}", err=True)

    if inputs is not None and inputs["damaged"]:
        # already reported: do not report the same model.json again as failing validation on reuse
        force = force or os.path.realpath(os.path.join(out_dir, name, "model.json")) == os.path.realpath(from_file)
    res = derive_model(n_modes=n_modes, params=arm, family=shapes, name=name, out_dir=out_dir, force=force,
                       progress=progress, parametric=parametric, notice=notice)
    d = res.description
    if not quiet:
        click.echo(f"model {d['name']}: {d['n_links']} link(s), modes per link {tuple(d['modes_per_link'])}, "
                   f"{shapes_text(d['link_shapes'])} shapes, {d['n_states']} states, "
                   f"inputs {', '.join(d['input_names']) or 'none (every joint locked)'}, "
                   f"source hash {d['input_hash'][:12]}")
        if parametric:
            click.echo("  parametric: run-time parameters " + ", ".join(p["name"] for p in d["parametric"]["params"])
                       + " (the numbers below are at the defaults)")
        for line in arm_summary(arm):
            click.echo("  " + line)
        click.echo("  natural frequencies (linearised model, Hz): "
                   + ", ".join(f"{f:.4f}" for f in d["natural_frequencies_hz"]))
        if d["exact_frequencies_hz"]:
            beam = "clamped-beam" if arm.links[0].locked else "hub-beam"
            label = (f"exact {beam} frequencies" if arm.payload_mass is None and arm.payload_inertia is None
                     else f"exact {beam}-payload frequencies") + (", no gravity" if arm.gravity else "")
            label = f"{label} (Hz): ".ljust(44)
            click.echo("  " + label + ", ".join(f"{f:.4f}" for f in d["exact_frequencies_hz"]))
        state = "reused derivation" if res.reused else "derived"
        click.echo(f"  {state} in {res.seconds:.2f} s; files {'written' if res.changed else 'unchanged'}:")
    for p in res.files:
        click.echo(f"  {p}")


def shapes_text(link_shapes: list[str]) -> str:
    """The links' families in one phrase: ``clamped-free`` when they agree, else ``hub-exact/clamped-loaded
    (per link)``."""
    if len(set(link_shapes)) == 1:
        return link_shapes[0]
    return "/".join(link_shapes) + " (per link)"


def notice(message: str) -> None:
    """Print *message* as ``warning: ...`` on stderr (also under --quiet)."""
    click.echo(f"warning: {message}", err=True)


def reporting_warnings(func, *args):
    """``func(*args)``, printing each :class:`~flmgen.derive.spec.limits.ParameterWarning` it issues (a value
    that looks like a unit mistake) as ``warning: ...`` on stderr (also under --quiet) once it returns."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ParameterWarning)
        out = func(*args)
    for w in caught:
        notice(str(w.message))
    return out


def arm_summary(arm: ArmSpec) -> list[str]:
    """Lines describing the arm: each link's section quantities, modes, joint mass and damping; the payload,
    gravity and foreshortening (a swapped width/height shows in the section quantities)."""
    out = []
    for i, link in enumerate(arm.links, 1):
        extra = f", joint mass {link.joint_mass:g} kg" if link.joint_mass is not None else ""
        if link.modal_ratios is not None:
            extra += ", damping: modal ratios " + ", ".join(f"{z:g}" for z in link.modal_ratios) + \
                " (D_kk = 2 zeta_k sqrt(K_kk M_kk))"
        elif link.kelvin_voigt is not None:
            extra += f", damping: Kelvin-Voigt c = {link.kelvin_voigt:g} s (D = c K)"
        if link.hub_radius:
            extra += f", hub radius r0 = {link.hub_radius:g} m (beam from r0 to r0 + L)"
        if link.locked:
            extra += f", joint {i} locked at theta{i} = {link.angle:g} rad (no coordinate, no input)"
        if link.joint_stiffness is not None:
            extra += (f", elastic joint k = {link.joint_stiffness:g} N m/rad, c = {link.joint_damping or 0.0:g} "
                      f"N m s/rad, rotor J_r = {link.rotor_inertia:g} kg m^2 (state theta_m)")
        if link.viscous_friction is not None:
            extra += f", viscous friction b = {link.viscous_friction:g} N m s/rad"
        if link.coulomb_friction is not None:
            extra += (f", Coulomb friction {link.coulomb_friction:g} N m smoothed as tanh(rate/{link.smoothing:g} "
                      "rad/s)")
        if link.torque_constant is not None:
            extra += (f", DC motor K_t = {link.torque_constant:g} N m/A, K_b = {link.back_emf:g} V s/rad, "
                      f"R = {link.resistance:g} ohm, gear ratio {link.gear_ratio or 1.0:g} (input: voltage, "
                      f"{link.motor_gain:.4g} N m/V, back-emf damping {link.motor_gain * link.motor_emf:.4g} N m s/rad)")
        out.append(f"link {i}: {link.modes} mode(s), L = {link.length:g} m, I = {link.second_moment:.4g} m^4, "
                   f"EI = {link.ei:.4g} N m^2, rho*A = {link.rho_a:.4g} kg/m, J_h = {link.hub_inertia:g} kg m^2, "
                   f"eta = J_h/(rho A L^3) = {link.eta:.4g}{extra}")
    if arm.payload_mass is not None or arm.payload_inertia is not None:
        if arm.payload_offset is not None and any(arm.payload_offset):
            a, b = arm.payload_offset
            out.append(f"payload: mass {arm.payload_mass or 0.0:g} kg, centre of mass at [{a:g}, {b:g}] m in the tip "
                       f"frame (along the tip tangent, along its normal), inertia {arm.payload_inertia or 0.0:g} kg m^2 "
                       "about it")
        else:
            out.append(f"payload: mass {arm.payload_mass or 0.0:g} kg at the last tip, inertia "
                       f"{arm.payload_inertia or 0.0:g} kg m^2 about it")
    if arm.gravity is not None:
        out.append(f"gravity: g = {arm.gravity:g} m/s^2, vertical plane, theta from the downward vertical")
    if arm.foreshortening:
        out.append("stiffening: foreshortening on (centrifugal"
                   + (" and gravitational tension" if arm.gravity is not None else "") + " terms)")
    elif arm.gravity is not None:
        out.append("stiffening: off (gravity to first order in delta, no tension stiffening)")
    return out


@click.command()
@click.option("--model", "model_name", default="flm2", show_default=True,
              help="Generated model name (under generated/) or path to its folder.")
@click.option("--samples", type=int, default=100, show_default=True, help="Number of sample states (1..100000).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the sample states (>= 0).")
@click.option("--alpha", type=float, default=1.0, show_default=True,
              help="SDC blend (finite): 1 Christoffel, 0 the paper's split.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@library_errors
def check(model_name, samples, seed, alpha, as_json):
    """Pointwise controllability of (A(x), B(x)) and observability of (A(x), H) at sample states."""
    from flmgen.control.checks import check_model, validate_check_inputs
    from flmgen.model.loader import load_model

    validate_check_inputs(samples, seed, alpha)
    model = load_model(model_name)
    model.require_inputs("the controllability check")
    rep = check_model(model, samples=samples, seed=seed, alpha=alpha)
    if as_json:
        click.echo(json.dumps(rep.as_dict(), indent=1, sort_keys=True))
        return
    click.echo(f"model {model_name}: {samples} states (origin + seeded random, seed {seed}), alpha = {alpha}")
    click.echo(f"  {'pair':<28} {'min PBH margin':>15}  verdict")
    ok = "controllable" if rep.controllable_everywhere else "NOT controllable somewhere"
    click.echo(f"  {'(A(x), B(x))':<28} {rep.controllability_margin:15.3e}  {ok}")
    for m, v in rep.observability_margin.items():
        ok = "observable" if rep.observable_everywhere[m] else "NOT observable somewhere"
        click.echo(f"  {'(A(x), H=' + m + ')':<28} {v:15.3e}  {ok}")
