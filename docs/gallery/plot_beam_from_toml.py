"""
Your own beam from a TOML file
==============================

An arm is a TOML file in SI units (:doc:`/guide/arm` lists every key). Here a steel strip, 0.6 m
long, on a lighter hub, in the ``[beam]`` / ``[hub]`` form of one link; ``derive_model`` is what
``flmgen derive --params steel.toml --modes 3`` runs. The derived folder is reused while the file
and the options are unchanged (its ``model.json`` carries their hash), so this example derives once.
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import flmgen
from flmgen.derive.api import derive_model
from flmgen.sim.scenario import Scenario, run_case

ROOT = next(p for p in Path.cwd().resolve().parents if (p / "pyproject.toml").exists())
CACHE = ROOT / ".cache" / "docs-models"       # where this site's examples derive their models
CACHE.mkdir(parents=True, exist_ok=True)

arm = CACHE / "steel.toml"
arm.write_text("""
[beam]
length = 0.6              # m
width = 0.002             # m, in the plane of motion
height = 0.02             # m
youngs_modulus = 200e9    # Pa
density = 7850.0          # kg/m^3
[hub]
inertia = 2e-4            # kg m^2
""")
result = derive_model(3, params=arm, name="steel3", out_dir=CACHE)
model = flmgen.load_model(result.folder)
print("reused an earlier derivation:", result.reused)
print("state:", model.state_names)
print("assumed modes, Hz:      ", np.round(model.natural_frequencies_hz, 3))
print("exact hub-beam modes, Hz:", np.round(model.module.EXACT_FREQUENCIES_HZ[:3], 3))

# %%
# Clamped-free shapes converge from above: the third frequency is the furthest from the exact
# hub-beam frequency equation. The shapes themselves, normalised to ∫ φ² ds = L:

s = np.linspace(0.0, model.params["links"][0]["length"], 121)
fig, ax = plt.subplots(figsize=(6, 3))
for k, phi in enumerate(model.module.mode_shapes(s)):
    ax.plot(s, phi, label=f"φ{k + 1}")
ax.set_xlabel("s (m)")
ax.set_ylabel("φ(s)")
ax.legend()
fig.tight_layout()

# %%
# The same step as the paper's, on this beam, with the paper's weights, in the compiled loop
# (``backend="c"`` compiles the generated C once and caches it).

cmodel = flmgen.load_model(result.folder, backend="c")
run = run_case(cmodel, "sdre", Scenario(solver="fast", duration=5.0))
fig, ax = plt.subplots(figsize=(6, 3))
ax.plot(run.t, run.x[:, 0])
ax.set_xlabel("t (s)")
ax.set_ylabel("θ (rad)")
fig.tight_layout()
plt.show()
