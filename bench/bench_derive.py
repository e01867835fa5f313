"""Derivation time of `flmgen derive --modes N` for N = 1, 2, 4, 8 (wall, interpreter start included).

Medians over repeats of a fresh process each; growth is reported against N = 1
measured in the same run. Aim (issue 2): N = 2 within 3 s, N = 8 within 30 s.
Then N = 2 and N = 8 with every optional physics on (issue 10: tip payload,
Kelvin-Voigt damping, gravity, foreshortening), against the plain model of the
same N measured in the same run.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
FLMGEN = Path(sys.executable).with_name("flmgen")
REPEATS = {1: 3, 2: 3, 4: 3, 8: 3}
#: every optional table of issue 10 on the paper's Table 1 beam
EVERYTHING = """
[payload]
mass = 0.1
inertia = 1e-4
[damping]
kelvin_voigt = 1.5e-3
[gravity]
g = 9.81
[options]
foreshortening = true
"""


def wall(n: int, out: str, params: str | None = None) -> float:
    extra = ["--params", params, "--name", f"all{n}"] if params else []
    t0 = time.perf_counter()
    subprocess.run([str(FLMGEN), "derive", "--modes", str(n), "--force", "-q", "--out", out, *extra],
                   check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def everything_file(folder: str) -> str:
    from flmgen.derive.params import default_params_text

    path = Path(folder) / "everything.toml"
    path.write_text(default_params_text() + EVERYTHING)
    return str(path)


def main() -> None:
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        python = time.perf_counter() - t0
        rows = []
        for n, reps in REPEATS.items():
            times = [wall(n, out) for _ in range(reps)]
            rows.append((n, statistics.median(times), min(times)))
        params = everything_file(out)
        full = []
        for n in (2, 8):
            times = [wall(n, out, params) for _ in range(3)]
            full.append((n, statistics.median(times), min(times)))
    base = rows[0][1]
    print(f"bare interpreter start: {python:.3f} s")
    print(f"{'N':>3} {'median wall (s)':>16} {'min (s)':>9} {'vs N=1':>8}")
    for n, med, mn in rows:
        print(f"{n:>3} {med:>16.2f} {mn:>9.2f} {med / base:>8.2f}x")
    plain = {n: med for n, med, _ in rows}
    print("with payload, Kelvin-Voigt damping, gravity and foreshortening:")
    print(f"{'N':>3} {'median wall (s)':>16} {'min (s)':>9} {'vs plain':>9}")
    for n, med, mn in full:
        print(f"{n:>3} {med:>16.2f} {mn:>9.2f} {med / plain[n]:>8.2f}x")


if __name__ == "__main__":
    main()
