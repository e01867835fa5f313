"""``flmgen sweep``: Monte Carlo and grid sweeps of the compiled closed loop on Dask (:mod:`flmgen.sweep.run`)."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import click

from flmgen.cli.errors import EXIT_INCOMPLETE, library_errors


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
        """Close the progress bar (if one is shown)."""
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
              help="Use an existing Dask cluster (e.g. tcp://host:8786); its workers must see the model folder. "
                   "It is verified (the Dask handshake, a scheduler's answer) before --out is created.")
@click.option("--connect-timeout", type=float, default=None, metavar="SECONDS",
              help="How long to try to reach --scheduler and complete its handshake, in (0, 3600]  [default: 10]")
@click.option("--chunk-size", type=int, default=None,
              help="Samples per task, 1..100000  [default: ceil(sqrt(samples))]")
@click.option("--restart", is_flag=True, help="Discard what --out holds (e.g. a sweep of another spec) and start over.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--quiet", "-q", is_flag=True, help="No progress output.")
@library_errors
def sweep(spec_file, out, workers, scheduler, connect_timeout, chunk_size, restart, no_figures, quiet):
    """Run a Monte Carlo / grid sweep of model parameters described by SPEC.toml.

    Writes samples.csv (one row per sample: parameters, seed, status, metrics),
    summary.json (percentiles, counts by status), the worst and median
    trajectories and figures into --out. Progress goes to stderr: a bar on a
    terminal, otherwise one line per chunk. One sweep at a time writes to a
    folder (a second one exits 2). If samples left the model's validity region,
    everything is written and the command then exits 3 saying how many.
    """
    from flmgen.sweep.run import connection_options, load_spec, require_dask, run_sweep

    require_dask()
    connection_options(workers, scheduler, connect_timeout)
    spec = load_spec(spec_file)  # the whole spec, against its model, before a cluster is contacted
    echo = (lambda msg: None) if quiet else (lambda msg: click.echo(msg, err=True))
    progress = None if quiet else ChunkProgress(sys.stderr.isatty())
    try:
        res = run_sweep(spec, out, workers=workers, scheduler=scheduler, chunk_size=chunk_size,
                        figures=not no_figures, restart=restart, connect_timeout=connect_timeout,
                        progress=progress, notice=echo)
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
               f"{f['samples_with_care_failures']}, left the validity region {f['left_validity']}")
    click.echo(f"wrote samples.csv, summary.json, worst.csv, median.csv{'' if no_figures else ' and figures'} to {out}")
    if res.left_validity:
        first, t = res.left_validity[0]
        when = f"t = {t:.6g} s" if math.isfinite(t) else "an unknown time"
        click.echo(f"error: {len(res.left_validity)} of {s['samples']} samples left the model's validity region "
                   f"(the first, sample {first}, at {when}); their rows in {Path(out) / 'samples.csv'} have status "
                   "left_validity, everything else is written", err=True)
        sys.exit(EXIT_INCOMPLETE)
