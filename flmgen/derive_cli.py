"""``flmgen derive`` and ``flmgen check``: thin wrappers over :mod:`derive` and :mod:`flmgen.checks`."""

from __future__ import annotations

import json
import os
import time

import click

from flmgen.clierrors import library_errors

FAMILIES = ("clamped-free", "hub-exact")


@click.command()
@click.option("--modes", "n_modes", type=int, default=2, show_default=True, help="Number of assumed modes N.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="Beam parameter TOML file (default: the paper's Table 1).")
@click.option("--shapes", type=click.Choice(FAMILIES), default="clamped-free", show_default=True,
              help="Assumed-mode family.")
@click.option("--name", default=None, help="Model name (default flm<N>, flm<N>_hub for hub-exact).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="generated", show_default=True,
              help="Output folder; the model goes to OUT/NAME/.")
@click.option("--force", is_flag=True, help="Derive again even when model.json is up to date.")
@click.option("--quiet", "-q", is_flag=True, help="Print only the files written.")
@library_errors
def derive(n_modes, params_file, shapes, name, out_dir, force, quiet):
    """Derive an N-mode model and emit its NumPy module and model description."""
    from flmgen.atomic import check_destination
    from flmgen.derive.api import default_name, derive_model, validate_name

    check_destination(os.path.join(out_dir, validate_name(name or default_name(n_modes, shapes))), "flmgen derive")

    t0 = time.perf_counter()

    def progress(msg: str) -> None:
        if not quiet:
            click.echo(f"  [{time.perf_counter() - t0:6.2f} s] {msg}", err=True)

    res = derive_model(n_modes=n_modes, params=params_file, family=shapes, name=name,
                       out_dir=out_dir, force=force, progress=progress)
    d = res.description
    if not quiet:
        click.echo(f"model {d['name']}: {d['n_modes']} mode(s), {shapes} shapes, "
                   f"{d['n_states']} states, source hash {d['input_hash'][:12]}")
        click.echo("  natural frequencies (linearised model, Hz): "
                   + ", ".join(f"{f:.4f}" for f in d["natural_frequencies_hz"]))
        click.echo("  exact hub-beam frequencies (Hz):            "
                   + ", ".join(f"{f:.4f}" for f in d["exact_frequencies_hz"]))
        state = "reused derivation" if res.reused else "derived"
        click.echo(f"  {state} in {res.seconds:.2f} s; files {'written' if res.changed else 'unchanged'}:")
    for p in res.files:
        click.echo(f"  {p}")


@click.command()
@click.option("--model", "model_name", default="flm2", show_default=True,
              help="Generated model name (under generated/) or path to its folder.")
@click.option("--samples", type=int, default=100, show_default=True, help="Number of sample states.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--alpha", type=float, default=1.0, show_default=True,
              help="SDC blend: 1 Christoffel, 0 the paper's split.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@library_errors
def check(model_name, samples, seed, alpha, as_json):
    """Pointwise controllability of (A(x), B(x)) and observability of (A(x), H) at sample states."""
    from flmgen.checks import check_model
    from flmgen.model import load_model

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
