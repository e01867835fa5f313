"""
The vertical two-link arm
=========================

``examples/vertical2.toml``: two links (8 mm wide in the plane of motion), a 0.5 kg joint mass and a
0.1 kg payload in a vertical plane (``[gravity] g = 9.81``, θ₁ from the downward vertical) with
foreshortening, one mode per link to keep this example fast (``flmgen derive --params
examples/vertical2.toml --modes 1``). The static equilibrium and the holding torques come from the
generated code; the SDRE law works about the equilibrium of the reference, joint by joint, with the
weights of ``examples/vertical2_weights.toml`` (the paper's barely damp a heavy pendulum).
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import flmgen
from flmgen.control.weights_file import load_weights
from flmgen.derive.api import derive_model
from flmgen.sim.scenario import Scenario, run_case

ROOT = next(p for p in Path.cwd().resolve().parents if (p / "pyproject.toml").exists())
CACHE = ROOT / ".cache" / "docs-models"
CACHE.mkdir(parents=True, exist_ok=True)

folder = derive_model(1, params=ROOT / "examples" / "vertical2.toml", name="vertical2", out_dir=CACHE).folder
model = flmgen.load_model(folder, backend="c")
print("state:", model.state_names)
print("hanging, flexible frequencies (Hz):", np.round(model.natural_frequencies_hz, 4))
x_eq, u_eq = model.equilibrium([1.0, 0.5])
print("holding torques at theta = (1.0, 0.5) rad (N m):", np.round(u_eq, 4))
print("link 1's tip sag / L:", round(float(-model.tip_deflection(x_eq)[0] / 0.9), 3))

# %%
# The step from hanging to (1.0, 0.5) rad, 6 s on the compiled path.

scenario = Scenario(reference=(1.0, 0.5), duration=6.0, solver="fast")
weights = load_weights(ROOT / "examples" / "vertical2_weights.toml", model.state_names, scenario.weights_for(model))
run = run_case(model, "sdre", Scenario(reference=(1.0, 0.5), duration=6.0, solver="fast", weights=weights))

fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
for j, i in enumerate(model.layout.joint_states):
    ax1.plot(run.t, run.x[:, i], label=f"θ{j + 1}")
    ax2.plot(run.t, run.u[:, j], label=f"τ{j + 1}")
ax1.set_ylabel("joint angle (rad)")
ax2.set_ylabel("joint torque (N m)")
ax2.set_xlabel("t (s)")
ax1.legend()
ax2.legend()
fig.tight_layout()

# %%
# The path of the payload (the last tip, ``tip_position(x)``, m, in the plane of motion) during the
# step, from hanging to the reference pose; the model's ``x`` axis points down.

tip = model.module.tip_position(run.x.T)
fig, ax = plt.subplots(figsize=(4.5, 4.5))
ax.plot(tip[1], -tip[0], lw=0.8)               # x points down the vertical (theta = 0 hangs)
ax.plot(tip[1, [0, -1]], -tip[0, [0, -1]], "o")
ax.set_aspect("equal")
ax.set_xlabel("horizontal (m)")
ax.set_ylabel("height (m)")
fig.tight_layout()
plt.show()
