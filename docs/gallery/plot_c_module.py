"""
The generated C module called from C
====================================

Another project imports a model by copying its folder: ``NAME.h`` / ``NAME.c`` are C99, need only
``<math.h>``, allocate nothing and keep no mutable globals; every function that solves with M(q)
returns a status (``FLM2_MODEL_*``). ``examples/open_loop.c`` applies a 0.05 N m torque pulse for
0.1 s to ``generated/flm2`` and integrates with RK4, printing t, θ (rad), the tip deflection (m) and
the energy (J) every 0.05 s:

.. literalinclude:: ../../examples/open_loop.c
   :language: c
   :lines: 16-

It is compiled and run here exactly as its header says
(``cc -std=c99 -O2 -I generated/flm2 examples/open_loop.c generated/flm2/flm2.c -lm``).
"""

import subprocess
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from flmgen.model.cbuild import find_compiler

ROOT = next(p for p in Path.cwd().resolve().parents if (p / "pyproject.toml").exists())
CACHE = ROOT / ".cache" / "docs-models"
CACHE.mkdir(parents=True, exist_ok=True)

exe = CACHE / "open_loop"
command = [*find_compiler(), "-std=c99", "-O2", "-I", str(ROOT / "generated" / "flm2"),
           str(ROOT / "examples" / "open_loop.c"), str(ROOT / "generated" / "flm2" / "flm2.c"), "-lm", "-o", str(exe)]
subprocess.run(command, check=True)
out = subprocess.run([str(exe), "1.0"], check=True, capture_output=True, text=True).stdout
print(out)

# %%
# After the pulse the energy stays constant (no damping, no input), to the digits RK4 at 0.1 ms
# keeps.

rows = np.array([[float(v) for v in line.split()] for line in out.splitlines() if not line.startswith("state")])
t, theta, tip, energy = rows.T
print(f"energy after the pulse: {energy[t > 0.1].min():.12f} .. {energy[t > 0.1].max():.12f} J")

fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
ax1.plot(t, theta, ".-")
ax1.set_ylabel("θ (rad)")
ax2.plot(t, 1e3 * tip, ".-")
ax2.set_ylabel("tip deflection (mm)")
ax2.set_xlabel("t (s)")
fig.tight_layout()
plt.show()
