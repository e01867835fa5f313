"""
A Monte Carlo sweep on Dask
===========================

A parametric model takes its physical parameters at run time, so a sweep needs one derivation:
``flmgen derive --modes 2 --parametric --params examples/sweep_beam.toml --name flm2p``. The sweep
varies Young's modulus (normal, 5 %), the payload mass (uniform 0 to 0.5 kg) and the hub inertia
(±10 %) as ``examples/sweep.toml`` does, here with 12 samples of a 4 s ``sdre`` case so that the
example stays short. ``run_sweep`` is what ``flmgen sweep`` runs: a local ``dask.distributed``
cluster (or ``scheduler="tcp://host:8786"`` for an external one), metrics only per sample, sample i
depending only on the seed and i.
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from flmgen.derive.api import derive_model
from flmgen.sweep.run import run_sweep
from flmgen.sweep.spec import spec_from_mapping

ROOT = next(p for p in Path.cwd().resolve().parents if (p / "pyproject.toml").exists())
CACHE = ROOT / ".cache" / "docs-models"
CACHE.mkdir(parents=True, exist_ok=True)

folder = derive_model(2, params=ROOT / "examples" / "sweep_beam.toml", name="flm2p", out_dir=CACHE,
                      parametric=True).folder
spec = spec_from_mapping({
    "model": {"path": str(folder)},
    "scenario": {"case": "sdre", "duration": 4.0, "reference": 1.57},
    "sampling": {"samples": 12, "seed": 2026, "rank_by": "settling_time"},
    "parameters": {
        "link1.youngs_modulus": {"distribution": "normal", "mean": 71e9, "rel_std": 0.05, "lower": 50e9},
        "payload.mass": {"distribution": "uniform", "low": 0.0, "high": 0.5},
        "link1.hub_inertia": {"distribution": "uniform", "nominal": 5.8598e-4, "rel": 0.10},
    },
})
# A cluster in this process (one worker thread), so that the example runs inside the site's build;
# ``flmgen sweep`` starts worker processes, one per CPU, or joins ``--scheduler tcp://host:8786``.
from distributed import Client, LocalCluster

with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, \
        Client(cluster) as client:
    result = run_sweep(spec, CACHE / "sweep", client=client, restart=True, figures=False)
print(f"{result.computed} samples computed, {result.reused} reused; state: {result.state}")

# %%
# ``samples.csv`` has one row per sample: its parameters and its metrics.

import csv

with open(result.out / "samples.csv") as fh:
    rows = list(csv.DictReader(fh))
print(", ".join(rows[0].keys()))
stats = result.summary["metrics"]["settling_time"]          # summary.json: statistics per metric
print("settling time (s): " + ", ".join(f"{k} {stats[k]:.3f}" for k in ("min", "p50", "p95", "max")))
mass = np.array([float(r["payload.mass"]) for r in rows])
settle = np.array([float(r["settling_time"]) for r in rows])
fig, ax = plt.subplots(figsize=(6, 3.2))
ax.plot(mass, settle, "o")
ax.set_xlabel("payload mass (kg)")
ax.set_ylabel("settling time, 2 % (s)")
fig.tight_layout()
plt.show()
