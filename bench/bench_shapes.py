"""What the mode family does to the two-link arm: examples/arm2.toml against the finite-element chain.

For each family (``--shapes``) and modes per link: the first four flexible frequencies of the model
linearised at rest (joints free) at elbow angles 0, pi/4 and pi/2, as errors against the FE frame
chain of ``tests/chain_refs.py`` (48 elements per link; 24 agree with it to 1.2e-6). Models are derived
into .cache/bench-shapes (reused when their inputs are unchanged). Run ``python bench/bench_shapes.py``
(optional argument: modes per link, default 2).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.linalg as sl  # noqa: E402

from flmgen.derive.api import derive_model  # noqa: E402
from flmgen.model.loader import load_model  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "tests"))  # once flmgen is imported: tests/flmgen mirrors the package

from chain_refs import fe_chain_frequencies_hz, table1_arm  # noqa: E402

FAMILIES = ("clamped-free", "clamped-loaded", "hub-exact")
ELBOWS = {"0": 0.0, "π/4": np.pi / 4, "π/2": np.pi / 2}


def rest_frequencies_hz(module, theta2: float) -> np.ndarray:
    """Flexible frequencies (Hz) of M(q) and K at rest with elbow angle *theta2*, the two joint modes dropped."""
    q = np.zeros(module.N_COORDS)
    q[1] = theta2
    w2 = sl.eigh(np.asarray(module.stiffness()), module.mass_matrix(q), eigvals_only=True)
    return np.sqrt(np.abs(w2[module.N_LINKS:])) / (2 * np.pi)


def main(modes: int = 2) -> None:
    out = ROOT / ".cache" / "bench-shapes"
    models = {fam: load_model(derive_model(modes, ROOT / "examples" / "arm2.toml", family=fam,
                                           name=f"arm2_{fam.replace('-', '_')}_{modes}", out_dir=out).folder)
              for fam in FAMILIES}
    print("| elbow θ2 | FE, first four (Hz) | " + " | ".join(f"{fam}, N = {modes} per link" for fam in FAMILIES)
          + " |")
    print("|---|---|" + "---|" * len(FAMILIES))
    for label, th2 in ELBOWS.items():
        fe = fe_chain_frequencies_hz(table1_arm(), [0.0, th2], 4, n_el=48, payload_mass=0.1, payload_inertia=1e-4)
        cells = []
        for fam in FAMILIES:
            err = rest_frequencies_hz(models[fam].module, th2)[:4] / fe - 1
            cells.append(", ".join(f"{100 * e:+.4f} %" for e in err))
        print(f"| {label} | " + ", ".join(f"{f:.4f}" for f in fe) + " | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
