"""The chain description's view of the arm derivation: its features and its names.

The equations are :func:`flmgen.derive.dynamics.arm.derive_arm`'s; this module gives them in the
chain description's terms (:mod:`flmgen.derive.description.chain`): :class:`ChainFeatures` (modal
damping only), and the chain names theta1, theta1_dot, delta1_1, ... for every number of links (the
arm's naming rule gives a single link the paper's names theta, delta1, ...).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

from flmgen.derive.dynamics.arm import ArmEquations, derive_arm
from flmgen.derive.dynamics.features import ArmFeatures, ArmSymbols
from flmgen.derive.dynamics.features import constant_names as arm_constant_names
from flmgen.derive.dynamics.features import make_symbols as arm_symbols
from flmgen.derive.dynamics.features import state_names as arm_state_names


@dataclass(frozen=True)
class ChainFeatures:
    """Optional physics of a chain: which joints carry a mass, payload, damped links."""

    modes: tuple
    joint_mass: tuple = ()        # link indices (1-based, >= 2) with a joint mass
    payload_mass: bool = False
    payload_inertia: bool = False
    damped: tuple = ()            # link indices with modal damping


def arm_features(feats: ChainFeatures) -> ArmFeatures:
    """The arm derivation's features of a chain."""
    n = len(feats.modes)
    damping = tuple("modal" if i in feats.damped else None for i in range(1, n + 1)) if feats.damped else ()
    return ArmFeatures(modes=tuple(feats.modes), joint_mass=tuple(feats.joint_mass), damping=damping,
                       payload_mass=feats.payload_mass, payload_inertia=feats.payload_inertia)


def state_names(modes: tuple) -> tuple[str, ...]:
    """theta1, theta1_dot, ..., thetan, thetan_dot, delta1_1, delta1_1_dot, ... (also for one link)."""
    if len(modes) > 1:
        return arm_state_names(tuple(modes))
    return ("theta1", "theta1_dot") + tuple(nm for k in range(1, modes[0] + 1)
                                            for nm in (f"delta1_{k}", f"delta1_{k}_dot"))


def coord_names(modes: tuple) -> tuple[str, ...]:
    return state_names(modes)[::2]


def constant_names(feats: ChainFeatures) -> list[str]:
    """Names of the chain's constants (values bound in the description)."""
    return arm_constant_names(arm_features(feats))


def make_symbols(feats: ChainFeatures) -> ArmSymbols:
    """The arm's symbols under the chain's names."""
    syms = arm_symbols(arm_features(feats))
    if syms.n_links > 1:
        return syms
    names = state_names(feats.modes)
    x = tuple(sp.Symbol(nm, real=True) for nm in names)
    return dataclasses.replace(syms, q=x[::2], qd=x[1::2], x=x,
                               qdd=tuple(sp.Symbol(f"{nm}_ddot", real=True) for nm in names[::2]),
                               tau=(sp.Symbol("tau1", real=True),),
                               q_eq=tuple(sp.Symbol(f"{nm}_eq", real=True) for nm in names[::2]))


@lru_cache(maxsize=16)
def derive_chain(feats: ChainFeatures) -> ArmEquations:
    """The arm derivation of *feats* (checked and proven there), under the chain's names."""
    eqs = derive_arm(arm_features(feats))
    if eqs.syms.n_links > 1:
        return eqs
    syms = make_symbols(feats)
    old, new = eqs.syms, syms
    rename = dict(zip(old.x + old.qdd + old.q_eq + old.tau, new.x + new.qdd + new.q_eq + new.tau))

    def ren(e):
        if e is None:
            return None
        if isinstance(e, list):
            return [v.xreplace(rename) for v in e]
        if isinstance(e, dict):
            return {k: v.xreplace(rename) for k, v in e.items()}
        return e.xreplace(rename)

    fields = {f.name: ren(getattr(eqs, f.name)) for f in dataclasses.fields(eqs) if f.name not in ("features", "syms")}
    return dataclasses.replace(eqs, syms=syms, **fields)
