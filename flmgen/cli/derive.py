"""``flmgen derive`` and ``flmgen check``: thin wrappers over :mod:`derive` and :mod:`flmgen.control.checks`."""

from __future__ import annotations

import json
import os
import time

import click

from flmgen.cli.errors import library_errors
from flmgen.derive.spec.params import BeamParams
from flmgen.errors import ParameterError

FAMILIES = ("clamped-free", "hub-exact")


@click.command()
@click.option("--modes", "n_modes", type=int, default=2, show_default=True, help="Number of assumed modes N.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="Beam parameter TOML file (default: the paper's Table 1).")
@click.option("--shapes", type=click.Choice(FAMILIES), default="clamped-free", show_default=True,
              help="Assumed-mode family.")
@click.option("--name", default=None,
              help="Model name, an identifier that shadows no Python module (default flm<N>, flm<N>_hub for hub-exact).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="generated", show_default=True,
              help="Output folder; the model goes to OUT/NAME/.")
@click.option("--from", "from_file", type=click.Path(dir_okay=False), default=None,
              help="Regenerate from a model's model.json (its parameters, shapes, modes and name); "
                   "the model goes back to the folder that holds it unless --out is given.")
@click.option("--force", is_flag=True,
              help="Derive again even when model.json is up to date; with --from, also from a model.json whose "
                   "parameters were edited after it was derived.")
@click.option("--parametric", is_flag=True,
              help="Physical parameters as run-time arguments (defaults: --params); clamped-free shapes only; "
                   "default name flm<N>p.")
@click.option("--quiet", "-q", is_flag=True, help="Print only the files written.")
@library_errors
def derive(n_modes, params_file, shapes, name, out_dir, from_file, force, quiet, parametric):
    """Derive an N-mode model: its NumPy module, C module, embedded SDRE step and model.json.

    Writes OUT/NAME/ (see the README for the files) and prints the natural
    frequencies of the linearised model next to the exact hub-beam ones.
    """
    from flmgen.derive.api import derive_model

    t0 = time.perf_counter()
    from flmgen.derive.api import default_name

    if from_file is not None:
        from flmgen.derive.regen import read_inputs

        ctx = click.get_current_context()
        for opt in ("n_modes", "params_file", "shapes"):
            if ctx.get_parameter_source(opt) is not click.core.ParameterSource.DEFAULT:
                raise ParameterError(f"--from gives the parameters, shapes and modes; do not combine it with "
                                     f"--{opt.replace('_file', '').replace('n_', '').replace('_', '-')}")
        inputs = reporting_warnings(read_inputs, from_file, force, notice)
        n_modes, params_file, shapes = inputs["n_modes"], inputs["params"], inputs["family"]
        if parametric and not inputs["parametric"] and name is None:
            # a parametric model made from a fixed one's description gets its own folder (flm<N>p)
            name = default_name(inputs["n_modes"], inputs["family"], True)
        name = name or inputs["name"]
        parametric = parametric or inputs["parametric"]
        if ctx.get_parameter_source("out_dir") is click.core.ParameterSource.DEFAULT:
            out_dir = inputs["out_dir"]
    from flmgen.atomic import check_destination
    from flmgen.derive.api import chain_default_name, validate_name
    from flmgen.derive.modes.shapes import validate_modes
    from flmgen.derive.spec.chain_params import ChainParams

    n_modes, shapes = validate_modes(n_modes, shapes)
    if parametric:
        from flmgen.derive.parametric import check_family

        check_family(shapes)
    params = (params_file if isinstance(params_file, (BeamParams, ChainParams))
              else load_params_reporting(params_file, n_modes))
    if name is None:
        name = (chain_default_name(params) if isinstance(params, ChainParams)
                else default_name(n_modes, shapes, parametric))
    check_destination(os.path.join(out_dir, validate_name(name)), "flmgen derive")

    def progress(msg: str) -> None:
        if not quiet:
            click.echo(f"  [{time.perf_counter() - t0:6.2f} s] {msg}", err=True)

    if from_file is not None and inputs["damaged"]:
        # already reported: do not report the same model.json again as failing validation on reuse
        force = force or os.path.realpath(os.path.join(out_dir, name, "model.json")) == os.path.realpath(from_file)
    res = derive_model(n_modes=n_modes, params=params, family=shapes, name=name, out_dir=out_dir, force=force,
                       progress=progress, parametric=parametric, notice=notice)
    d = res.description
    if not quiet:
        click.echo(f"model {d['name']}: {d['n_modes']} mode(s), {shapes} shapes, "
                   f"{d['n_states']} states, source hash {d['input_hash'][:12]}")
        if parametric:
            click.echo("  parametric: run-time parameters " + ", ".join(p["name"] for p in d["parametric"]["params"])
                       + " (the numbers below are at the defaults)")
        if d.get("kind") == "chain":
            for line in chain_summary(d):
                click.echo("  " + line)
        else:
            click.echo("  " + beam_summary(params))
            for line in physics_summary(params):
                click.echo("  " + line)
        click.echo("  natural frequencies (linearised model, Hz): "
                   + ", ".join(f"{f:.4f}" for f in d["natural_frequencies_hz"]))
        if d.get("kind") != "chain":
            label = ("exact hub-beam frequencies" if params.payload_mass is None and params.payload_inertia is None
                     else "exact hub-beam-payload frequencies") + (", no gravity" if params.gravity else "")
            label = f"{label} (Hz): ".ljust(44)
            click.echo("  " + label + ", ".join(f"{f:.4f}" for f in d["exact_frequencies_hz"]))
        state = "reused derivation" if res.reused else "derived"
        click.echo(f"  {state} in {res.seconds:.2f} s; files {'written' if res.changed else 'unchanged'}:")
    for p in res.files:
        click.echo(f"  {p}")


def notice(message: str) -> None:
    """Print *message* as ``warning: ...`` on stderr (also under --quiet)."""
    click.echo(f"warning: {message}", err=True)


def reporting_warnings(func, *args):
    """``func(*args)``, printing each :class:`~flmgen.derive.spec.params.ParameterWarning` it issues (a value
    that looks like a unit mistake) as ``warning: ...`` on stderr (also under --quiet) once it returns."""
    import warnings

    from flmgen.derive.spec.params import ParameterWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ParameterWarning)
        out = func(*args)
    for w in caught:
        notice(str(w.message))
    return out


def load_params_reporting(path, n_modes: int | None = None):
    """Load the beam parameters (:func:`flmgen.derive.spec.params.load_params`, *n_modes* the derivation's
    mode count); print each unit-mistake warning as ``warning: ...`` on stderr at once (the derivation
    still runs)."""
    from flmgen.derive.spec.params import load_params

    return reporting_warnings(load_params, path, n_modes)


def chain_summary(desc: dict) -> list[str]:
    """Lines describing a chain's links (modes, section quantities, joint masses, payload)."""
    out = [f"chain of {desc['n_links']} link(s), modes per link {tuple(desc['modes_per_link'])}, "
           f"inputs {', '.join(desc['input_names'])} (joint torques)"]
    for i, link in enumerate(desc["params"]["links"], 1):
        rho_a = link["density"] * link["width"] * link["height"]
        extra = f", joint mass {link['joint_mass']:g} kg" if "joint_mass" in link else ""
        out.append(f"link {i}: L = {link['length']:g} m, EI = {link['youngs_modulus'] * link['second_moment']:.4g} "
                   f"N m^2, rho*A = {rho_a:.4g} kg/m, J_h = {link['hub_inertia']:g} kg m^2{extra}")
    p = desc["params"]
    if "payload_mass" in p or "payload_inertia" in p:
        out.append(f"payload: mass {p.get('payload_mass', 0.0):g} kg, inertia {p.get('payload_inertia', 0.0):g} "
                   "kg m^2 at the last tip")
    return out


def physics_summary(params) -> list[str]:
    """Lines naming the optional physics the model uses (payload, damping, gravity, stiffening)."""
    out = []
    if params.payload_mass is not None or params.payload_inertia is not None:
        out.append(f"payload: mass {params.payload_mass or 0.0:g} kg at the tip, inertia "
                   f"{params.payload_inertia or 0.0:g} kg m^2 about the tip")
    if params.damping_ratios is not None:
        out.append("damping: modal ratios " + ", ".join(f"{z:g}" for z in params.damping_ratios)
                   + " (D_ii = 2 zeta_i sqrt(K_ii M_ii))")
    elif params.kelvin_voigt is not None:
        out.append(f"damping: Kelvin-Voigt c = {params.kelvin_voigt:g} s (D = c K)")
    if params.gravity is not None:
        out.append(f"gravity: g = {params.gravity:g} m/s^2, vertical plane, theta from the downward vertical")
    if params.foreshortening:
        out.append("stiffening: foreshortening on (centrifugal"
                   + (" and gravitational tension" if params.gravity is not None else "") + " terms)")
    elif params.gravity is not None:
        out.append("stiffening: off (gravity to first order in delta, no tension stiffening)")
    return out


def beam_summary(params) -> str:
    """One line with the section quantities the model uses (a swapped width/height shows here)."""
    return (f"beam: I = {params.second_moment:.4g} m^4, EI = {params.ei:.4g} N m^2, "
            f"rho*A = {params.rho_a:.4g} kg/m, eta = I_H/(rho A L^3) = {params.eta:.4g}")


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
