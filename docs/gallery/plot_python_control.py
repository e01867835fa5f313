"""
python-control on a linearisation
=================================

``flmgen.export.python_control.statespace`` is a named ``control.StateSpace`` of a model linearised
at a state and input (default: at rest, zero torques). Here the Table 1 link: its poles, the
frequency response from the hub torque to the tip deflection, and an LQR design on the
linearisation compared with the SDRE gain at the origin (the SDRE law's first step is this LQR).
"""

import control
import matplotlib.pyplot as plt
import numpy as np

import flmgen
from flmgen.export.python_control import statespace

model = flmgen.load_model("flm2")
sys = statespace(model, outputs=["theta", "tip_deflection"])
print(sys)
print("poles (rad/s):", np.round(np.sort_complex(control.poles(sys)), 3))

# %%
# The flexible poles sit at the natural frequencies (2π f) and the rigid body at the origin.

print("natural frequencies (Hz):", np.round(model.natural_frequencies_hz, 4))
print("|pole| / 2π of the flexible poles (Hz):",
      np.round(np.unique(np.round(np.abs(control.poles(sys)[np.abs(control.poles(sys)) > 1]) / (2 * np.pi), 6)), 4))

# %%
# The frequency response from the hub torque to the tip deflection: a resonance at each mode, and
# the antiresonances of a non-collocated output.

omega = np.logspace(0, 3.5, 600)
resp = control.frequency_response(sys[1, 0], omega)
fig, ax = plt.subplots(figsize=(7, 3.2))
ax.loglog(omega / (2 * np.pi), np.abs(resp.complex).ravel())
for f in model.natural_frequencies_hz:
    ax.axvline(f, color="k", lw=0.5, ls="--")
ax.set_xlabel("frequency (Hz)")
ax.set_ylabel("|v(L) / τ| (m / N m)")
fig.tight_layout()

# %%
# LQR on the linearisation with the paper's weights at the origin (Q = diag(1, ...), R = 2)
# against the gain of the SDRE law there, from the model's own SDC pair.

import scipy.linalg

from flmgen.control.design import paper_weights

w = paper_weights(model.layout)                  # Section 6.1: Q(z) = diag(base + gain z^2), R = 2
Q, R = np.diag(w.base), w.r * np.eye(1)
K_lqr, _, _ = control.lqr(sys.A, sys.B, Q, R)
A0, B0 = model.sdc(np.zeros(model.n_states))     # the SDC pair at the origin (z = 0)
P = scipy.linalg.solve_continuous_are(A0, B0, Q, R)
K_sdre = np.linalg.solve(R, B0.T @ P)
print("LQR gain on the linearisation:", np.array2string(K_lqr.ravel(), precision=4))
print("SDRE gain at the origin:      ", np.array2string(K_sdre.ravel(), precision=4))
print(f"largest difference: {float(np.max(np.abs(K_lqr - K_sdre))):.1e}")
plt.show()
