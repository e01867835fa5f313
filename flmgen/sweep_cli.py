"""``flmgen sweep``: Monte Carlo and grid sweeps of the compiled closed loop on Dask (:mod:`flmgen.sweep`)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from flmgen.clierrors import library_errors


class ChunkProgress:
    """Progress on stderr: a bar on a terminal, otherwise one line per finished chunk."""

    def __init__(self, tty: bool, echo=None):
        self.tty = tty
        self.echo = echo or (lambda msg: click.echo(msg, err=True))
        self.bar = None
        self.shown = 0
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int, chunk) -> None:
        if chunk is None:
            self.t0 = time.perf_counter()
            if self.tty:
                self.bar = click.progressbar(length=total, label="sampling", file=sys.stderr, show_eta=True)
                self.bar.__enter__()
            return
        if self.bar is not None:
            self.bar.update(done - self.shown)
            self.shown = done
        else:
            self.echo(f"  samples {chunk[0]}-{chunk[1] - 1} done: {done}/{total} "
                      f"({time.perf_counter() - self.t0:.1f} s)")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None


def _fmt(v) -> str:
    return "inf" if v is None else f"{v:.4g}"


@click.command()
@click.argument("spec_file", metavar="SPEC.toml", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--out", required=True, type=click.Path(path_type=Path),
              help="Output folder (flmgen marks it; a non-empty folder without the mark is refused). A rerun with "
                   "the same spec resumes: only the missing chunks are computed.")
@click.option("--workers", type=int, default=None,
              help="Worker processes of the local Dask cluster (one thread each)  [default: the CPUs]")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Use an existing Dask cluster (e.g. tcp://host:8786); its workers must see the model folder.")
@click.option("--chunk-size", type=int, default=None,
              help="Samples per task, 1..100000  [default: ceil(sqrt(samples))]")
@click.option("--restart", is_flag=True, help="Discard what --out holds (e.g. a sweep of another spec) and start over.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--quiet", "-q", is_flag=True, help="No progress output.")
@library_errors
def sweep(spec_file, out, workers, scheduler, chunk_size, restart, no_figures, quiet):
    """Run a Monte Carlo / grid sweep of model parameters described by SPEC.toml.

    Writes samples.csv (one row per sample: parameters, seed, status, metrics),
    summary.json (percentiles, counts by status), the worst and median
    trajectories and figures into --out. Progress goes to stderr: a bar on a
    terminal, otherwise one line per chunk.
    """
    from flmgen.errors import ParameterError
    from flmgen.sweep import load_spec, require_dask, run_sweep

    require_dask()
    if workers is not None and scheduler is not None:
        raise ParameterError("give either --workers or --scheduler, not both")
    spec = load_spec(spec_file)
    echo = (lambda msg: None) if quiet else (lambda msg: click.echo(msg, err=True))
    progress = None if quiet else ChunkProgress(sys.stderr.isatty())
    try:
        res = run_sweep(spec, out, workers=workers, scheduler=scheduler, chunk_size=chunk_size,
                        figures=not no_figures, restart=restart, progress=progress, notice=echo)
    finally:
        if progress is not None:
            progress.close()
    s = res.summary
    counts = ", ".join(f"{k} {v}" for k, v in s["counts"].items() if v)
    click.echo(f"{s['samples']} samples ({counts}); computed {res.computed}, reused {res.reused}")
    for name, st in s["metrics"].items():
        if name in ("diverged", "care_failures"):
            continue
        click.echo(f"  {name:<15} p5 {_fmt(st['p5']):>10}  p50 {_fmt(st['p50']):>10}  p95 {_fmt(st['p95']):>10}"
                   + (f"  ({st['inf']} not finite)" if st["inf"] else ""))
    f = s["failures"]
    click.echo(f"  diverged {f['diverged']}, CARE failed {f['care_failed']}, samples with CARE failures "
               f"{f['samples_with_care_failures']}")
    click.echo(f"wrote samples.csv, summary.json, worst.csv, median.csv{'' if no_figures else ' and figures'} to {out}")
