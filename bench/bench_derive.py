"""Derivation time of `flmgen derive --modes N` for N = 1, 2, 4, 8 (wall, interpreter start included).

Medians over repeats of a fresh process each; growth is reported against N = 1
measured in the same run. Aim: N = 2 within 3 s, N = 8 within 30 s.
Then N = 2 and N = 8 with every optional physics on (tip payload,
Kelvin-Voigt damping, gravity, foreshortening), against the plain model of the
same N measured in the same run.
Then arms of several links (``[[link]]``): two links x 2 modes (``examples/arm2.toml``) and
three links x 2 modes (the same links plus a third with a joint mass), and the two links in a
vertical plane with foreshortening (``examples/vertical2.toml``), derive + emit, against
the single-link N = 2 model of the same run; wall and child CPU time (on a loaded machine the CPU
time is the steadier figure). Aim: 2x2 within 15 s, 3x2 within 60 s.
``python bench/bench_derive.py --chains`` runs only the chain part (with its N = 2 baseline).

One run on a shared 2-core machine (numpy 2.4.6, scipy 1.17.1, ``OPENBLAS_NUM_THREADS=1``; absolute
times are noisy there and ratios swing between runs) printed:

* N = 2: 1.42 s, N = 8: 2.29 s plain (median of 3, wall including interpreter start); with payload,
  Kelvin-Voigt damping, gravity and foreshortening all on: N = 2: 2.37 s, N = 4: 8.50 s,
  N = 8: 138 s (the exact foreshortened kinetic energy: its quartic terms in the modal coordinates
  dominate the symbolic stage and the common-subexpression pass; with the second-order truncation it
  was 5.9 s);
* two links x 2 modes 5.46 s (derive + emit, median); in a later run (--chains): two links x 2 modes
  6.85 s, three links x 2 modes 43.3 s, the vertical two links x 2 modes with foreshortening 30.6 s
  (23.9 s CPU; most of it the common-subexpression pass and printing of the exact foreshortened
  expressions and reading the description back, the symbolic derivation about 3 s).
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
FLMGEN = Path(sys.executable).with_name("flmgen")
REPEATS = {1: 3, 2: 3, 4: 3, 8: 3}
#: every optional table (payload, damping, gravity, foreshortening) on the paper's Table 1 beam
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


ROOT = Path(__file__).resolve().parents[1]
THIRD_LINK = """
[[link]]
length = 0.6
width = 0.0032
height = 0.019
youngs_modulus = 71e9
density = 2710.0
second_moment = 5.253e-11
hub_inertia = 2e-4
joint_mass = 0.3
"""


def chain_files(folder: str) -> dict[str, str]:
    """{label: parameter file} of the benchmarked chains."""
    arm2 = (ROOT / "examples" / "arm2.toml").read_text()
    links, payload = arm2.split("[payload]")
    path3 = Path(folder) / "arm3.toml"
    path3.write_text(links + THIRD_LINK + "\n[payload]" + payload)
    return {"2 links x 2 modes": str(ROOT / "examples" / "arm2.toml"), "3 links x 2 modes": str(path3),
            "vertical 2 x 2 + fs": str(ROOT / "examples" / "vertical2.toml")}


def chain_run(params: str, out: str, name: str) -> tuple[float, float]:
    """(wall, child CPU) seconds of one chain derivation."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([str(FLMGEN), "derive", "--params", params, "--modes", "2", "--name", name, "--force", "-q",
                    "--out", out], check=True, stdout=subprocess.DEVNULL)
    wall_s = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall_s, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def chains(out: str, base: float) -> None:
    print("serial chains (derive + emit, --modes 2):")
    print(f"{'chain':>18} {'median wall (s)':>16} {'median CPU (s)':>15} {'vs N=2 single':>14}")
    for k, (label, params) in enumerate(chain_files(out).items()):
        runs = [chain_run(params, out, f"arm{k + 2}") for _ in range(3)]
        med = statistics.median(w for w, _ in runs)
        cpu = statistics.median(c for _, c in runs)
        print(f"{label:>18} {med:>16.2f} {cpu:>15.2f} {med / base:>13.1f}x")


def everything_file(folder: str) -> str:
    from flmgen.derive.spec.parse import default_text as default_params_text

    path = Path(folder) / "everything.toml"
    path.write_text(default_params_text() + EVERYTHING)
    return str(path)


def main() -> None:
    if "--chains" in sys.argv[1:]:
        with tempfile.TemporaryDirectory() as out:
            base = statistics.median(wall(2, out) for _ in range(3))
            print(f"single link N = 2: median wall {base:.2f} s")
            chains(out, base)
        return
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
        chain_base = dict((n, med) for n, med, _ in rows)[2]
        chains(out, chain_base)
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
