"""Chain models derived once per test session, shared by the chain test modules."""

from __future__ import annotations

from pathlib import Path

from conftest import ROOT, import_generated
from derive_cache import derived_folder, derived_text

LINK = """
[[link]]
length = {length}
width = 0.0032
height = 0.019
youngs_modulus = 71e9
density = 2710.0
second_moment = 5.253e-11
hub_inertia = {hub}
{extra}
"""

#: a three-link chain with joint masses, a payload and damping on link 2 (modes 1, 1, 1)
ARM3 = (LINK.format(length=0.5, hub=5.8598e-4, extra="modes = 1")
        + LINK.format(length=0.4, hub=2e-4, extra="modes = 1\njoint_mass = 0.3\nmodal_ratios = [0.02]")
        + LINK.format(length=0.3, hub=1e-4, extra="modes = 1\njoint_mass = 0.2")
        + "[payload]\nmass = 0.05\ninertia = 2e-5\n")

#: one link written as [[link]]: the Table 1 beam with a payload
ONE = LINK.format(length=0.9, hub=5.8598e-4, extra="modes = 2") + "[payload]\nmass = 0.1\ninertia = 1e-4\n"


PCHAIN_LINK = """
[[link]]
length = {length!r}
width = 0.0032
height = 0.019
youngs_modulus = {e!r}
density = 2710.0
second_moment = 5.253e-11
hub_inertia = {hub!r}
modes = {modes}
{extra}
"""


def param_chain(l1: float = 0.5, e2: float = 71e9, mp: float = 0.1, mh: float = 0.3, kv: float = 1e-3,
                zeta: float = 0.02) -> str:
    """A two-link chain (2 + 1 modes) with Kelvin-Voigt damping on link 1, a joint mass and modal damping on
    link 2 and a payload, for the parametric-chain tests (the defaults: the parametric model's)."""
    return (PCHAIN_LINK.format(length=l1, e=71e9, hub=5.8598e-4, modes=2, extra=f"kelvin_voigt = {kv!r}")
            + PCHAIN_LINK.format(length=0.4, e=e2, hub=2e-4, modes=1,
                                 extra=f"joint_mass = {mh!r}\nmodal_ratios = [{zeta!r}]")
            + f"[payload]\nmass = {mp!r}\ninertia = 2e-5\n")


#: non-default parameters of :func:`param_chain` by name, and the same chain written as a file
PCHAIN_AT = {"link2.youngs_modulus": 60e9, "payload.mass": 0.3, "link1.length": 0.8, "link2.joint_mass": 0.45,
             "link1.kelvin_voigt": 2e-3, "link2.damping_ratios": [0.03]}
PCHAIN_AT_TOML = param_chain(l1=0.8, e2=60e9, mp=0.3, mh=0.45, kv=2e-3, zeta=0.03)


def derived(name: str, text: str | None = None, n_modes: int = 2) -> Path:
    """Derive the chain *text* (None: examples/arm2.toml) as *name*, once per test run
    (:mod:`derive_cache`); return its folder (shared: copy it before changing its files)."""
    if text is None:
        return derived_folder(n_modes, ROOT / "examples" / "arm2.toml", name=name)
    return derived_text(text, name, n_modes)


def module(name: str, text: str | None = None, n_modes: int = 2):
    return import_generated(derived(name, text, n_modes))


def random_states(mod, count: int, seed: int, scale_q: float = 0.5, scale_d: float = 0.01):
    """Seeded states (N_STATES, count): joint angles/rates ~ scale_q, deltas ~ scale_d (m), their rates 10x."""
    import numpy as np

    rng = np.random.default_rng(seed)
    X = rng.normal(size=(mod.N_STATES, count))
    for k in mod.JOINT_STATES:
        X[k] *= 2.0
        X[k + 1] *= scale_q * 4
    for states in mod.LINK_MODE_STATES:
        for k in states:
            X[k] *= scale_d
            X[k + 1] *= scale_d * 10
    return X
