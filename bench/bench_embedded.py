"""Embedded control + filter step per sample: microseconds, sample budgets, workspace and stack.

Run as ``python bench/bench_embedded.py [--steps K] [--rounds R]`` from the repository root.

For flm2, arm2 (generated/) and a one-link beam with N = 8 and N = 12 modes (derived once into
.cache/bench-embedded), a C driver (bench/embedded_step.c) runs the paper's closed loop at 10 kHz
(hub step to 90 deg, paper configs, kf-full filter) and times only the embedded step of each
sample: ``NAME_sdre_control`` + ``NAME_kf_step`` (both CAREs, warm-started). Printed per model:
the mean and the 99th percentile per sample (median over rounds), the share of a 1 kHz and a
10 kHz sample budget (of the mean), the controller + filter workspace bytes, the CARE solver
restarts, and the worst-path stack of the two steps from GCC's ``-fcallgraph-info=su``
(``-fstack-usage`` frames summed along the deepest call chain; -O2).

One run on the 2-core machine with nothing else running (``OPENBLAS_NUM_THREADS=1``) printed, us per
sample (% of a 10 kHz budget), workspace bytes, stack bytes: flm2 7.1 (7.1 %), 38 128, 1 968; arm2 58
(58 %), 118 224, 4 528; N = 8: 159, 262 992, 5 776; N = 12: 425, 546 128, 11 488 (the deepest chain
at N = 12 runs through the model's NAME_sdc, 11 kB of its own); no solver restarts.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from flmgen.control.embedded import load_library  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DRIVER = Path(__file__).resolve().parent / "embedded_step.c"
CACHE = ROOT / ".cache" / "bench-embedded"


def model_folders():
    """(label, folder) of the four benchmarked models; the N = 8 / 12 beams derived on first use."""
    from flmgen.derive.api import derive_model

    out = [("flm2 (n=6)", ROOT / "generated" / "flm2"), ("arm2 (n=8)", ROOT / "generated" / "arm2")]
    for N in (8, 12):
        folder = CACHE / f"beam{N}"
        if not (folder / f"beam{N}.c").is_file():
            derive_model(N, None, name=f"beam{N}", out_dir=CACHE)
        out.append((f"1 link N={N} (n={2 * N + 2})", folder))
    return out


def driver(folder: Path):
    name = folder.name
    flags = (f"-DFL_PREFIX={name}", f"-DFL_UPREFIX={name.upper()}", f'-DFL_MODEL_H="{name}.h"',
             f'-DFL_SDRE_H="{name}_sdre.h"')
    lib = load_library(folder, extra_sources=[DRIVER], extra_flags=flags, stem="bench_embedded",
                       extra_symbols=("eb_run",)).lib
    lib.eb_run.restype = ctypes.c_int
    lib.eb_run.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_void_p]
    lib.eb_workspace_bytes.restype = ctypes.c_ulong
    lib.eb_counts.argtypes = [ctypes.c_void_p]
    return lib


def worst_stack(folder: Path) -> int:
    """Deepest stack (bytes) of NAME_sdre_control and NAME_kf_step: -fcallgraph-info=su frames summed."""
    name = folder.name
    cc = shutil.which(os.environ.get("CC", "cc")) or "cc"
    nodes, edges = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for src in (f"{name}.c", f"{name}_sdre.c"):
            subprocess.run([cc, "-std=c99", "-O2", "-fstack-usage", "-fcallgraph-info=su", f"-I{folder}", "-c",
                            str(folder / src), "-o", str(Path(tmp) / (src + ".o"))], check=True, cwd=tmp)
        for ci in Path(tmp).glob("*.ci"):
            for line in ci.read_text().splitlines():
                m = re.match(r'node: \{ title: "([^"]+)" label: "([^"]*)"', line)
                if m:
                    size = re.search(r"\\n(\d+) bytes", m.group(2))
                    fn = m.group(1).rsplit(":", 1)[-1]
                    if size:
                        nodes[fn] = max(nodes.get(fn, 0), int(size.group(1)))
                m = re.match(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', line)
                if m:
                    edges.setdefault(m.group(1).rsplit(":", 1)[-1], set()).add(m.group(2).rsplit(":", 1)[-1])
    memo: dict[str, int] = {}

    def depth(fn, active=()):
        if fn in active:
            raise SystemExit(f"recursion through {fn}: no static stack bound")
        if fn not in memo:
            memo[fn] = nodes.get(fn, 0) + max((depth(g, (*active, fn)) for g in edges.get(fn, ())), default=0)
        return memo[fn]

    return max(depth(f"{name}_sdre_control"), depth(f"{name}_kf_step"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="samples per round (10 kHz)")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    models = [(label, folder, driver(folder)) for label, folder in model_folders()]
    dt = 1e-4
    per = {label: [] for label, _, _ in models}
    p99 = {label: [] for label, _, _ in models}
    t = np.zeros(args.steps)
    for _ in range(args.rounds):  # interleaved: each model once per round
        for label, _, lib in models:
            done = lib.eb_run(args.steps, dt, 1.57, t.ctypes.data)
            if done != args.steps:
                raise SystemExit(f"{label}: the loop stopped at sample {done}")
            per[label].append(t.mean())
            p99[label].append(np.percentile(t, 99))
    print(f"embedded control + filter step per sample (paper configs, kf-full, hub step at 10 kHz, "
          f"{args.steps} samples, median of {args.rounds} interleaved rounds)")
    print(f"{'model':22s} {'us/sample':>10s} {'p99 us':>8s} {'% 1 kHz':>8s} {'% 10 kHz':>9s} "
          f"{'workspace B':>12s} {'stack B':>8s} {'restarts':>9s}")
    for label, folder, lib in models:
        us, q = np.median(per[label]) * 1e6, np.median(p99[label]) * 1e6
        counts = (ctypes.c_long * 8)()
        lib.eb_counts(counts)
        print(f"{label:22s} {us:10.1f} {q:8.1f} {us / 10:7.2f}% {us:8.1f}% {lib.eb_workspace_bytes():12d} "
              f"{worst_stack(folder):8d} {counts[2] + counts[6]:9d}")


if __name__ == "__main__":
    main()
