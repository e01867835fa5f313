"""Compare two runs' CSVs (``flmgen simulate`` output) column by column over their common time span.

``python -m flmgen.sim.crosscheck REFERENCE.csv OTHER.csv [--tol 1e-6]`` prints, for
every column the two files share (``u``, the states, the estimates), the
largest absolute difference over the rows of the shorter run and that
difference relative to the column's largest magnitude, and exits 1 when the
largest relative difference exceeds ``--tol``. ``make demo`` uses it to check
the compiled closed loop against the Python reference loop (same sampled
scenario, same noise): they agree to about 1e-10.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def read_run_csv(path: str | Path) -> tuple[list[str], np.ndarray]:
    """Header and rows (shape (K, n_columns)) of a ``<case>.csv`` written by :func:`flmgen.sim.scenario.write_csv`."""
    path = Path(path)
    with path.open() as fh:
        header = fh.readline().strip().split(",")
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return header, rows


def compare_runs(ref: tuple[list[str], np.ndarray], other: tuple[list[str], np.ndarray]) -> dict:
    """Per shared column: ``(max |difference|, max |difference| / max |reference|)``.

    The rows are matched by time (the runs must share the record grid); the
    comparison covers the common span, i.e. the shorter run.

    Raises
    ------
    ValueError
        Different time grids, or no common column besides ``t``.
    """
    (h1, a), (h2, b) = ref, other
    n = min(len(a), len(b))
    t1, t2 = a[:n, h1.index("t")], b[:n, h2.index("t")]
    if not np.allclose(t1, t2, rtol=0, atol=1e-9 * max(1.0, float(np.abs(t1).max()))):
        raise ValueError("the two runs are recorded on different time grids (use the same --record-rate)")
    cols = [c for c in h1 if c != "t" and c in h2]
    if not cols:
        raise ValueError("the two files share no column besides t")
    out = {}
    for c in cols:
        x, y = a[:n, h1.index(c)], b[:n, h2.index(c)]
        diff = float(np.abs(x - y).max())
        scale = float(np.abs(x).max())
        out[c] = (diff, diff / scale if scale > 0 else diff)
    return {"rows": n, "t_end": float(t1[-1]), "columns": out}


def main(argv: list[str] | None = None) -> int:
    """Command line: compare two run CSVs; exit 0 within ``--tol``, 1 beyond it, 2 on unreadable input."""
    ap = argparse.ArgumentParser(prog="python -m flmgen.sim.crosscheck", description=__doc__.splitlines()[0])
    ap.add_argument("reference")
    ap.add_argument("other")
    ap.add_argument("--tol", type=float, default=1e-6, help="largest relative difference accepted (default 1e-6)")
    args = ap.parse_args(argv)
    try:
        res = compare_runs(read_run_csv(args.reference), read_run_csv(args.other))
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"cross-check over {res['rows']} rows (t = 0 .. {res['t_end']:g} s): {args.reference} vs {args.other}")
    worst = max(res["columns"].items(), key=lambda kv: kv[1][1])
    for c, (d, r) in res["columns"].items():
        print(f"  {c:<14} max |diff| {d:.3e}   relative {r:.2e}")
    ok = worst[1][1] <= args.tol
    print(f"largest relative difference {worst[1][1]:.2e} ({worst[0]}): {'OK' if ok else 'FAILED'} "
          f"(tolerance {args.tol:g})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
