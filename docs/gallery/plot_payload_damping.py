"""
A payload and damping
=====================

The Table 1 link with a 0.2 kg payload at its tip (``[payload]``), once without damping and once with
2 % modal damping on each mode (``[damping] modal_ratios``: D_ii = 2 ζ_i √(K_ii m_ii)). The payload
lowers the frequencies; the damping makes a released link ring down, and adds little under SDRE
control, whose weights damp the modes far more strongly. Both models are derived
into the examples' cache and reused by later builds.
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import flmgen
from flmgen.derive.api import derive_model
from flmgen.sim.metrics import run_metrics
from flmgen.sim.scenario import Scenario, run_case

ROOT = next(p for p in Path.cwd().resolve().parents if (p / "pyproject.toml").exists())
CACHE = ROOT / ".cache" / "docs-models"
CACHE.mkdir(parents=True, exist_ok=True)

TABLE1 = """
[beam]
length = 0.9
width = 0.0032
height = 0.019
youngs_modulus = 71e9
density = 2710.0
second_moment = 5.253e-11
[hub]
inertia = 5.8598e-4
[payload]
mass = 0.2                # kg at the tip
inertia = 1e-4            # kg m^2 about it
"""
models = {}
for name, extra in (("payload", ""), ("payload_damped", "[damping]\nmodal_ratios = [0.02, 0.02]\n")):
    path = CACHE / f"{name}.toml"
    path.write_text(TABLE1 + extra)
    folder = derive_model(2, params=path, name=name, out_dir=CACHE).folder
    models[name] = flmgen.load_model(folder, backend="c")

table1 = flmgen.load_model("flm2")
print("Table 1 alone, Hz:  ", np.round(table1.natural_frequencies_hz, 3))
print("with the payload, Hz:", np.round(models["payload"].natural_frequencies_hz, 3))

# %%
# Released from rest with a 5 mm first-mode deflection and no torque: the undamped link rings on,
# the damped one decays as e^(-ζ ω t) with ζ = 0.02.

from scipy.integrate import solve_ivp

fig, ax = plt.subplots(figsize=(7, 3))
for name, model in models.items():
    x0 = np.zeros(model.n_states)
    x0[2] = 0.005
    sol = solve_ivp(lambda t, x, m=model: m.f(x, [0.0]), (0.0, 1.0), x0, method="DOP853", rtol=1e-8, atol=1e-11,
                    t_eval=np.linspace(0.0, 1.0, 1001))
    ax.plot(sol.t, 1e3 * model.tip_deflection(sol.y)[0], label=name, lw=0.8)
ax.set_xlabel("t (s)")
ax.set_ylabel("tip deflection (mm)")
ax.legend()
fig.tight_layout()

# %%
# The step under SDRE control, full state, 6 s; the modal coordinate δ₁ and the decay times
# ``metrics.json`` would record.

fig, ax = plt.subplots(figsize=(7, 3))
for name, model in models.items():
    run = run_case(model, "sdre", Scenario(solver="fast", duration=6.0))
    m = run_metrics(run, model)
    decay = ", ".join(f"{v:.2f}" for v in m["vibration_decay_s"].values())
    print(f"{name:15s} settles in {m['settling_time_s']:.2f} s, modes decay in {decay} s")
    ax.plot(run.t, 1e3 * run.x[:, 2], label=name, lw=0.8)
ax.set_xlabel("t (s)")
ax.set_ylabel("δ₁ (mm)")
ax.legend()
fig.tight_layout()
plt.show()
