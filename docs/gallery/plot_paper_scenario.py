"""
The paper's scenario
====================

Section 6 of the reference paper, "Vibration Control of Flexible Link Manipulator Using SDRE
Controller and Kalman Filtering": the Table 1 link with two clamped-free modes (the committed model
``generated/flm2``) makes a 1.57 rad step under SDRE control with Section 6.1's weights. ``sdre`` is
full-state feedback, ``kf-full`` closes the loop on the SDRE Kalman estimate from the encoder and the
strain gauges, with seeded sensor noise. Both run on the compiled path: the model's C code, the C
Riccati solver and a 10 kHz sampled loop (``flmgen simulate --case all --backend c --solver fast``).
"""

import matplotlib.pyplot as plt

import flmgen
from flmgen.sim.scenario import Scenario, format_table, run_case, scenario_metrics

model = flmgen.load_model("flm2", backend="c")
scenario = Scenario(solver="fast")
runs = {case: run_case(model, case, scenario) for case in ("sdre", "kf-full")}
print(format_table(scenario_metrics(model, runs, scenario)))

# %%
# The hub angle and the tip deflection. The tip deflection is ``tip_deflection(x)``, the deflection
# of the link's tip in its own frame (m); both cases settle in about 3.9 s without overshoot.

fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
for case, run in runs.items():
    ax1.plot(run.t, run.x[:, 0], label=case)
    ax2.plot(run.t, 1e3 * model.tip_deflection(run.x.T)[0], label=case)
ax1.axhline(1.57, color="k", lw=0.6, ls="--")
ax1.set_ylabel("hub angle θ (rad)")
ax2.set_ylabel("tip deflection v(L) (mm)")
ax2.set_xlabel("t (s)")
ax1.legend()
ax1.set_title("flm2: a 1.57 rad step under SDRE control")
fig.tight_layout()
plt.show()
