"""
An FMU in fmpy
==============

``flmgen export-fmu --model flm2 --out fmu/`` writes an FMI 2.0 FMU (Model Exchange and
Co-Simulation) of a generated model: inputs ``INPUT_NAMES`` (here ``tau``, N m), outputs ``y`` and the
tip deflection per link. Any FMI importer runs it; here fmpy, with a torque pulse on the hub.
``--controller`` exports the SDRE closed loop on the embedded step instead.
"""

from pathlib import Path

import fmpy
import matplotlib.pyplot as plt
import numpy as np

from flmgen.export.fmu import export_fmu

ROOT = next(p for p in Path.cwd().resolve().parents if (p / "pyproject.toml").exists())
CACHE = ROOT / ".cache" / "docs-models"
CACHE.mkdir(parents=True, exist_ok=True)

fmu = export_fmu("flm2", out_dir=CACHE / "fmu")
description = fmpy.read_model_description(str(fmu))
for v in description.modelVariables:
    if v.causality in ("input", "output"):
        print(f"{v.causality:6s} {v.name:22s} {v.unit or ''}")

# %%
# A 0.05 N m torque for 0.1 s, then the arm coasts; Co-Simulation with fmpy's default step.

signal = np.array([(0.0, 0.05), (0.1, 0.05), (0.1, 0.0), (1.0, 0.0)],
                  dtype=[("time", np.float64), ("tau", np.float64)])
result = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3, input=signal, fmi_type="CoSimulation")
names = result.dtype.names
print("recorded:", ", ".join(names))

fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
ax1.plot(result["time"], result["theta"], label="theta")
ax1.plot(result["time"], result["y"], label="y = theta + v(L)/L", lw=0.8)
ax1.set_ylabel("rad")
ax1.legend()
ax2.plot(result["time"], 1e3 * result["tip_deflection"])
ax2.set_ylabel("tip deflection (mm)")
ax2.set_xlabel("t (s)")
fig.tight_layout()
plt.show()
