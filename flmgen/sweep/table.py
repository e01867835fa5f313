"""The sweep's table and summary (:mod:`flmgen.sweep.run`): samples.csv / .parquet, summary.json, worst and median.

Worst and median
----------------
Samples that ran (status ok, diverged, care_failed) are ordered by the key
``(severity, rank_by, modes not decayed, sum of the finite decay times, peak_torque)``:
severity 2 for diverged, 1 for care_failed, 0 for ok; "modes not decayed" counts
the ``decay_<k>`` that are +inf (or NaN); a missing or NaN metric counts as
+inf; ties go to the lower index. So with a run shorter than the settling time
(every settling_time +inf) the vibration decides. ``rank_by = "decay_max"`` is
the largest ``decay_<k>``. The worst sample has the largest key; the median is
the lower median of the ok samples in that order. Samples that did not run to
their end with metrics (invalid_params, left_validity, error) are not ranked;
they are counted in the summary's ``failures``.
"""

from __future__ import annotations

import csv
import json
import math
import numbers
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from flmgen.model.layout import torque_columns
from flmgen.sweep.spec import METRIC_ORDER, SweepSpec

#: sample statuses: the runner's four; "left_validity" for a run stopped because the state left the model's
#: validity region (:class:`flmgen.errors.ModelValidityError`); "error" for a runner that raised otherwise
STATUSES = ("ok", "diverged", "care_failed", "invalid_params", "left_validity", "error")
#: the column of the simulated time (s) at which a left_validity sample stopped (NaN in the other rows)
LEFT_VALIDITY_T = "left_validity_t"
PERCENTILES = (5, 25, 50, 75, 95)


def clean_metrics(metrics: object) -> dict:
    """The numeric entries of *metrics* (flags as 0/1, None as NaN), keys as strings; {} for a non-dict."""
    out = {}
    if isinstance(metrics, dict):
        for k, v in metrics.items():
            if isinstance(v, bool):
                out[str(k)] = int(v)
            elif isinstance(v, numbers.Integral):
                out[str(k)] = int(v)
            elif isinstance(v, numbers.Real):
                out[str(k)] = float(v)
            elif v is None:
                out[str(k)] = math.nan
    return out


def metric_names(rows: Sequence[dict]) -> list[str]:
    """The metric columns in table order (:data:`METRIC_ORDER`, then any other in sorted order)."""
    names = {k for r in rows for k in r.get("metrics", {})}
    decays = sorted((k for k in names if re.fullmatch(r"decay_\d+", k)), key=lambda k: int(k[6:]))
    order = []
    for k in METRIC_ORDER:
        order += decays if k == "decay_*" else ([k] if k in names else [])
    return order + sorted(names - set(order))


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    return str(v)


def table(spec: SweepSpec, rows: Sequence[dict]) -> tuple[list[str], list[list]]:
    """Header and rows of samples.csv: ``index, seed, status, <parameters>, <metrics>, message``."""
    pnames = [p.name for p in spec.parameters]
    mnames = metric_names(rows)
    header = ["index", "seed", "status", *pnames, *mnames, "message"]
    body = []
    for r in sorted(rows, key=lambda r: r["index"]):
        m = r.get("metrics", {})
        body.append([r["index"], r["seed"], r["status"], *(float(r["params"][p]) for p in pnames),
                     *(m.get(k, math.nan) for k in mnames), r.get("message", "")])
    return header, body


def write_table(path: Path, header: list[str], body: list[list]) -> None:
    """Write *header* and the rows of *body* to the CSV file *path* (numbers formatted by the table's rule)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        for row in body:
            w.writerow([_fmt(v) for v in row])


def write_parquet(path: Path, header: list[str], body: list[list]) -> bool:
    """samples.parquet through pyarrow; False when pyarrow is not importable."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    cols = {h: [row[j] for row in body] for j, h in enumerate(header)}
    pq.write_table(pa.table(cols), path)
    return True


def percentile(values: Sequence[float], q: float) -> float:
    """The *q*-th percentile (linear interpolation between closest ranks, numpy's default) of non-NaN
    *values*, which may hold +-inf (inf when the interpolation touches an infinite value)."""
    v = sorted(values)
    if not v:
        return math.nan
    h = (len(v) - 1) * q / 100.0
    lo, hi = math.floor(h), math.ceil(h)
    if v[lo] == v[hi]:
        return float(v[lo])
    if math.isinf(v[lo]) or math.isinf(v[hi]):
        return v[hi] if math.isinf(v[hi]) else v[lo]
    return float(v[lo] + (h - lo) * (v[hi] - v[lo]))


def _json_num(v: float):
    return None if not math.isfinite(v) else v


def column_stats(values: Sequence[float]) -> dict:
    """Counts, min / percentiles / max over the non-NaN values (+inf kept: null in JSON), mean and
    std over the finite ones."""
    vals = [float(v) for v in values]
    real = [v for v in vals if not math.isnan(v)]
    fin = [v for v in real if math.isfinite(v)]
    out = {"n": len(vals), "finite": len(fin), "inf": sum(1 for v in real if math.isinf(v)),
           "nan": len(vals) - len(real)}
    out["min"] = _json_num(min(real)) if real else None
    for q in PERCENTILES:
        out[f"p{q}"] = _json_num(percentile(real, q)) if real else None
    out["max"] = _json_num(max(real)) if real else None
    out["mean"] = float(np.mean(fin)) if fin else None
    out["std"] = float(np.std(fin)) if fin else None
    return out


_SEVERITY = {"diverged": 2, "care_failed": 1, "ok": 0}


def _metric(r: dict, name: str) -> float:
    m = r.get("metrics", {})
    if name == "decay_max":
        vals = [float(v) for k, v in m.items() if re.fullmatch(r"decay_\d+", k)]
        v = max(vals) if vals else math.nan
    else:
        v = float(m.get(name, math.nan))
    return math.inf if math.isnan(v) else v


def rank_key(r: dict, rank_by: str) -> tuple:
    """The ordering of the module docstring (without the index tie-break)."""
    decays = [_metric(r, k) for k in r.get("metrics", {}) if re.fullmatch(r"decay_\d+", k)]
    stuck = sum(1 for v in decays if math.isinf(v))
    return (_SEVERITY[r["status"]], _metric(r, rank_by), stuck, sum(v for v in decays if math.isfinite(v)),
            _metric(r, "peak_torque"))


def worst_and_median(rows: Sequence[dict], rank_by: str) -> tuple[dict | None, dict | None]:
    """The worst sample (largest key, lower index on ties) and the lower median of the ok samples."""
    ran = [r for r in rows if r["status"] in _SEVERITY]
    worst = max(ran, key=lambda r: (*rank_key(r, rank_by), -r["index"])) if ran else None
    ok = sorted((r for r in rows if r["status"] == "ok"), key=lambda r: (*rank_key(r, rank_by), r["index"]))
    median = ok[(len(ok) - 1) // 2] if ok else None
    return worst, median


def summarise(spec: SweepSpec, rows: Sequence[dict]) -> dict:
    """The summary.json document (without the run's timing)."""
    header, body = table(spec, rows)
    counts = {s: sum(1 for r in rows if r["status"] == s) for s in STATUSES}
    cf = [float(r.get("metrics", {}).get("care_failures", math.nan)) for r in rows]
    pnames = [p.name for p in spec.parameters]
    mnames = header[3 + len(pnames):-1]
    col = {h: [row[j] for row in body] for j, h in enumerate(header)}
    return {
        "spec_hash": spec.hash,
        "samples": len(rows),
        "counts": counts,
        "failures": {"diverged": counts["diverged"], "care_failed": counts["care_failed"],
                     "invalid_params": counts["invalid_params"], "left_validity": counts["left_validity"],
                     "error": counts["error"],
                     "samples_with_care_failures": sum(1 for v in cf if v > 0),
                     "care_failures_total": float(sum(v for v in cf if math.isfinite(v)))},
        "metrics": {k: column_stats(col[k]) for k in mnames},
        "parameters": {k: column_stats(col[k]) for k in pnames},
        "percentiles": list(PERCENTILES),
        "notes": ("null in min/p*/max means +inf (not settled / not decayed within the run); NaN values are "
                  "excluded and counted in 'nan'; mean and std are over the finite values"),
    }


def state_names(model_dir: Path, n: int) -> list[str]:
    """The state names of the model in *model_dir* (its ``model.json``), or ``x0 .. x{n-1}`` if unreadable or not *n*."""
    try:
        names = json.loads((Path(model_dir) / "model.json").read_text()).get("state_names")
    except (OSError, ValueError, AttributeError):
        names = None
    return list(names) if isinstance(names, list) and len(names) == n else [f"x{k}" for k in range(n)]


def write_trajectory(path: Path, traj: dict, names: list[str]) -> None:
    """Write one sample's trajectory to the CSV file *path*.

    Parameters
    ----------
    path : Path
    traj : dict
        ``t`` (K,) s, ``u`` (K, NU) N m (or V), ``x`` (K, NS) in SI units, optionally ``xhat`` (K, NS).
    names : list of str
        The NS state names (the columns of ``x``; ``<name>_hat`` for ``xhat``).
    """
    t = np.asarray(traj["t"], dtype=float)
    x = np.asarray(traj["x"], dtype=float).reshape(len(t), -1)
    u = np.asarray(traj["u"], dtype=float).reshape(len(t), -1)
    cols, head = [t[:, None], u, x], ["t", *torque_columns(u.shape[1]), *names]
    if traj.get("xhat") is not None:
        cols.append(np.asarray(traj["xhat"], dtype=float).reshape(len(t), -1))
        head += [f"{n}_hat" for n in names]
    np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(head), comments="", fmt="%.10g")


def same_metrics(a: dict, b: dict) -> bool:
    """Whether two metric dicts agree exactly on their numeric entries (NaN equal to NaN)."""
    a, b = clean_metrics(a), clean_metrics(b)
    if a.keys() != b.keys():
        return False
    return all((math.isnan(a[k]) and math.isnan(b[k])) if isinstance(a[k], float) and math.isnan(a[k])
               else a[k] == b[k] for k in a)
