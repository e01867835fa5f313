"""Building an arm's model description: the derivation's expressions and the links' modal constants.

:func:`build_description` derives the equations of the arm's features
(:func:`flmgen.derive.dynamics.arm.derive_arm`), binds every named constant to its value (the modal
integrals of each link, :mod:`flmgen.derive.modes.shapes`, 50-digit), computes the natural
frequencies at rest and, for an arm of one link, the exact frequencies of its hub-link(-payload)
system, and returns the JSON-ready description of :mod:`flmgen.derive.description.schema`. Only
the arm, the mode family, the name and the parametric flag enter it: a ``[beam]`` file and the same
arm written as one ``[[link]]`` give the same description apart from ``name`` and the hashes.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import mpmath
import sympy as sp

import flmgen
from flmgen.derive.description.parse import remember
from flmgen.derive.description.schema import (
    FORMAT_VERSION,
    SDC_PARAMETERISATIONS,
    expression_text,
    layout,
    rotor_states,
    state_units,
    with_content_hash,
)
from flmgen.derive.dynamics.arm import ArmEquations, derive_arm
from flmgen.derive.dynamics.features import constant_names, coord_names, input_names, link_damping, output_names, state_names
from flmgen.derive.modes.loads import outboard_loads
from flmgen.derive.modes.shapes import ModalData, exact_frequencies_hz, modal_data
from flmgen.derive.parametric import parametric_section
from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.support import supported
from flmgen.errors import DerivationError
from flmgen.templates import DERIVATION_FOLDERS


def generator_fingerprint() -> str:
    """SHA-256 over the derive package's sources, the derivation's templates and the copied C solver.

    Any change to the generator changes the fingerprint, hence the input hash, so a stale
    ``generated/`` is detected and a cached derivation is not reused.
    """
    digest = hashlib.sha256(f"flmgen {flmgen.__version__} format {FORMAT_VERSION}\n".encode())
    here = Path(__file__).resolve().parents[1]  # the derive package, every subpackage
    for f in sorted(here.rglob("*.py"), key=lambda p: p.relative_to(here).as_posix()):
        digest.update(f.relative_to(here).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    tmpl = resources.files("flmgen.templates")
    # fmu/ and paper/ are rendered by flmgen export-fmu and the paper preset, never by a derivation
    for folder in DERIVATION_FOLDERS:
        for name in sorted(p.name for p in tmpl.joinpath(folder).iterdir() if p.name.endswith(".j2")):
            digest.update(f"{folder}/{name}".encode() + b"\0" + tmpl.joinpath(folder, name).read_bytes() + b"\0")
    csrc = resources.files("flmgen.csrc")
    for name in ("care.h", "care.c"):  # every model gets a private, prefixed copy (NAME_care.[ch])
        digest.update(name.encode() + b"\0" + csrc.joinpath(name).read_bytes() + b"\0")
    return digest.hexdigest()


def input_hash(arm: ArmSpec, family: str, parametric: bool, fingerprint: str) -> str:
    """SHA-256 of everything a model depends on: the arm (modes resolved), the mode family, the
    parametric flag and the generator's fingerprint (not the model's name)."""
    body = {"arm": arm.as_dict(), "family": family, "parametric": bool(parametric), "generator": fingerprint}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def link_modal_data(arm: ArmSpec, family: str) -> list[ModalData]:
    """The modal data of every link: the family of :meth:`ArmSpec.link_shapes`, hub-exact and clamped-loaded
    shapes carrying the link's tip load (:func:`~flmgen.derive.modes.loads.outboard_loads`), with the
    integrals of the foreshortened kinetic energy with foreshortening."""
    return [modal_data(link, fam, foreshortening=arm.foreshortening, tip_load=load)
            for link, fam, load in zip(arm.links, arm.link_shapes(family), outboard_loads(arm))]


def constant_values(arm: ArmSpec, data: list[ModalData]) -> dict[str, float]:
    """The value of every named constant of the arm's derivation
    (:func:`flmgen.derive.dynamics.features.constant_names`; 50-digit, rounded once)."""
    features = arm.features()
    values: dict[str, float] = {}
    with mpmath.workdps(50):
        for i, (link, md) in enumerate(zip(arm.links, data), 1):
            L = mpmath.mpf(link.length)
            rho_a = mpmath.mpf(link.density) * mpmath.mpf(link.width) * mpmath.mpf(link.height)
            values |= {f"L{i}": link.length, f"MASS{i}": float(rho_a * L), f"SR{i}": float(rho_a * L**2 / 2),
                       f"JB{i}": float(rho_a * L**3 / 3), f"JH{i}": link.hub_inertia}
            if link.joint_mass is not None:
                values[f"MH{i}"] = link.joint_mass
            if link.hub_radius:
                values[f"R0{i}"] = link.hub_radius
            if link.locked:
                values[f"ANGLE{i}"] = link.angle
            kind = link_damping(features, i)
            for k in range(1, md.n_modes + 1):
                values |= {f"S0_{i}_{k}": md.s0[k - 1], f"S_{i}_{k}": md.s[k - 1], f"TIP_{i}_{k}": md.tip[k - 1],
                           f"SLOPE_{i}_{k}": md.slope[k - 1]}
                for j in range(k, md.n_modes + 1):
                    values |= {f"M_{i}_{k}_{j}": md.m[k - 1][j - 1], f"K_{i}_{k}_{j}": md.k[k - 1][j - 1],
                               f"FS_{i}_{k}_{j}": md.fs[k - 1][j - 1], f"G_{i}_{k}_{j}": md.g_cent[k - 1][j - 1],
                               f"TG_{i}_{k}_{j}": md.tg[k - 1][j - 1]}
                    if kind == "kelvin_voigt":
                        values[f"D_{i}_{k}_{j}"] = link.kelvin_voigt * md.k[k - 1][j - 1]
                if kind == "modal":
                    values[f"D_{i}_{k}_{k}"] = 2.0 * link.modal_ratios[k - 1] * math.sqrt(
                        md.k[k - 1][k - 1] * md.m[k - 1][k - 1])
            values |= {f"FV_{i}_{j + 1}_{k + 1}_{m + 1}": v for (j, k, m), v in md.fv.items()}
            values |= {f"FF_{i}_{j + 1}_{k + 1}_{p + 1}_{m + 1}": v for (j, k, p, m), v in md.ff.items()}
        for i, link in enumerate(arm.links, 1):
            values |= {f"KJ{i}": link.joint_stiffness, f"CJ{i}": link.joint_damping, f"JR{i}": link.rotor_inertia}
            values |= {f"BV{i}": link.viscous_friction, f"TC{i}": link.coulomb_friction, f"EPS{i}": link.smoothing,
                       f"KM{i}": link.motor_gain, f"KE{i}": link.motor_emf}
    values |= {"MP": arm.payload_mass, "JP": arm.payload_inertia, "GRAV": arm.gravity}
    if arm.payload_offset is not None:
        values |= {"PA": arm.payload_offset[0], "PB": arm.payload_offset[1]}
    names = constant_names(features)
    missing = [k for k in names if values.get(k) is None]
    if missing:  # pragma: no cover (programming error: the naming rule and the binding disagree)
        raise DerivationError(f"no value for the constants {', '.join(missing)}")
    return {k: float(values[k]) for k in sorted(names)}


def _mp_matrix(m: sp.Matrix, sub: dict) -> mpmath.matrix:
    """*m* (constants only) at the values *sub* (50-digit sympy Floats), as an mpmath matrix."""
    return mpmath.matrix([[mpmath.mpf(str(sp.N(m[i, j].xreplace(sub), 50))) for j in range(m.shape[1])]
                          for i in range(m.shape[0])])


def rest_frequencies_hz(eqs: ArmEquations, values: dict[str, float]) -> list[float]:
    """Flexible natural frequencies (Hz) of the model linearised at rest, 50-digit.

    Without gravity the NJ free joints (no stiffness; a locked joint is no coordinate) are condensed out:
    M_eff = M_dd - M_dt M_tt^-1 M_td, and the frequencies solve det(K_dd - w^2 M_eff) = 0. With gravity the
    linearisation is about hanging (q = 0) with the stiffness K + dF/dq(0); its NJ lowest
    frequencies (the pendulum modes) are left out, so NM flexible ones remain either way. With elastic
    joints the whole system is solved and its NJ rigid modes (0 Hz) left out: NM + (one per elastic
    joint) remain.
    """
    syms = eqs.syms
    nj, nm = syms.n_joints, syms.n_modes
    if nm + len(syms.rotors) == 0:
        return []
    with mpmath.workdps(50):
        sub = {sp.Symbol(k, real=True): sp.Float(mpmath.mpf(v), 50) for k, v in values.items()}
        M = _mp_matrix(eqs.M_rest, sub)
        K = _mp_matrix(eqs.K, sub)
        if eqs.features.gravity:
            at_rest = {s: 0 for s in syms.x}
            K += _mp_matrix(eqs.F.jacobian(sp.Matrix(syms.q)).xreplace(at_rest), sub)
            drop = nj
        elif syms.rotors:   # the joints are free, the springs of the elastic joints not: NJ rigid modes at 0 Hz
            drop = nj
        elif nj == 0:       # every joint locked: the clamped arm, nothing to condense
            drop = 0
        else:
            Mtt, Mtd, Mdd = M[0:nj, 0:nj], M[0:nj, nj:nj + nm], M[nj:nj + nm, nj:nj + nm]
            M, K = Mdd - Mtd.T * mpmath.inverse(Mtt) * Mtd, K[nj:nj + nm, nj:nj + nm]
            drop = 0
        Li = mpmath.inverse(mpmath.cholesky((M + M.T) / 2))
        S = Li * K * Li.T
        eig = mpmath.eigsy((S + S.T) / 2, eigvals_only=True)
        w2 = sorted(eig[i] for i in range(S.rows))[drop:]
        return [float(mpmath.sqrt(max(v, 0)) / (2 * mpmath.pi)) for v in w2]


def expression_values(eqs: ArmEquations) -> dict:
    """Every expression of the description (the keys of :data:`flmgen.derive.description.schema.EXPRESSIONS`)."""
    nq = len(eqs.syms.q)
    gamma = eqs.gravity_gamma if eqs.gravity_gamma is not None else sp.zeros(nq, nq)
    return {
        "mass_matrix": eqs.M, "coriolis_vector": eqs.h, "coriolis_matrix": eqs.C, "stiffness": eqs.K,
        "damping": eqs.D, "gravity_force": eqs.F, "gravity_gamma": gamma,
        "sdc_numerator": eqs.numerators, "output": eqs.outputs, "tip_deflection": eqs.tips,
        "tip_position": eqs.tip_position, "energy": eqs.energy, "jacobian_rhs": eqs.jacobian_rhs,
        "mass_derivative_qdd": eqs.mass_derivative_qdd, "equilibrium_residual": eqs.equilibrium_residual,
        "equilibrium_stiffness": eqs.equilibrium_stiffness, "equilibrium_torque": eqs.equilibrium_torque,
        "friction_force": eqs.friction, "input_matrix": eqs.input_matrix,
    }


def expressions(eqs: ArmEquations) -> dict:
    """Every expression of the description as text (the shapes of :mod:`flmgen.derive.description.schema`)."""
    return expression_text(expression_values(eqs))


def build_description(arm: ArmSpec, family: str, name: str, progress: Callable[[str], None] | None = None,
                      parametric: bool = False) -> dict:
    """Derive the arm and return its description (JSON-ready, :mod:`flmgen.derive.description.schema`).

    Parameters
    ----------
    arm : ArmSpec
        With every link's modes set (:meth:`ArmSpec.with_modes`).
    family : {"clamped-free", "hub-exact", "clamped-loaded"}
        The derivation's family (``--shapes``); each link's own is :meth:`ArmSpec.link_shapes`.
    name : str
        Model name (module and C prefix), already validated.
    progress : callable, optional
        Called with a short message at each stage.
    parametric : bool
        Add the ``parametric`` section (:mod:`flmgen.derive.parametric`): the parameters become
        run-time arguments of the generated code, the arm's values their defaults.

    Raises
    ------
    ParameterError
        What :func:`flmgen.derive.spec.support.supported` refuses; a link whose modes are not set
        (:meth:`ArmSpec.features`).
    DerivationError
        A symbolic check or proof failed.
    """
    say = progress or (lambda msg: None)
    supported(arm, family, parametric)
    features = arm.features()
    modes = features.modes
    section = {}
    if parametric:
        say("dimensionless modal table (50-digit)")
        section["parametric"] = parametric_section(arm)
    say("mode shapes and modal integrals per link (50-digit)")
    data = link_modal_data(arm, family)
    values = constant_values(arm, data)
    say("exact kinetic energy, Euler-Lagrange equations, Christoffel C, SDC proofs")
    eqs = derive_arm(features)
    say("natural frequencies (50-digit)")
    natural = rest_frequencies_hz(eqs, values)
    # one link: the hub-beam(-payload) frequency equation, with its hub radius and the offset payload as its
    # tip body (none for an elastic joint: the rotor and the spring are not in it)
    elastic = features.elastic
    exact = (list(exact_frequencies_hz(arm.links[0], modes[0], tip_load=outboard_loads(arm)[0]))
             if arm.n_links == 1 and not elastic else [])
    nl, nm = arm.n_links, sum(modes)
    locked = features.locked
    nj = nl - len(locked)
    joints, link_states = layout(modes, locked, elastic)
    if elastic:
        section["rotor_states"] = rotor_states(modes, locked, elastic)
    fingerprint = generator_fingerprint()
    derived = expression_values(eqs)
    desc = with_content_hash({
        "format": FORMAT_VERSION,
        "name": name,
        "generator": {"name": "flmgen", "version": flmgen.__version__, "fingerprint": fingerprint},
        "input_hash": input_hash(arm, family, parametric, fingerprint),
        "arm": arm.as_dict(),
        "params_units": arm.units(),
        "params_hash": arm.digest(),
        "features": features.as_dict(),
        "mode_family": family,
        "link_shapes": list(arm.link_shapes(family)),
        "n_links": nl,
        "modes_per_link": list(modes),
        "n_modes": nm,
        "n_coords": nj + nm + len(elastic),
        "n_states": 2 * (nj + nm + len(elastic)),
        "n_inputs": nj,
        "state_names": list(state_names(modes, locked, elastic)),
        "state_units": state_units(modes, locked, elastic),
        "coord_names": list(coord_names(modes, locked, elastic)),
        "input_names": list(input_names(modes, locked, features.motor)),
        "output_names": list(output_names(modes, locked)),
        "joint_states": joints,
        "link_mode_states": link_states,
        "link_modes": [[shape.as_dict() for shape in md.shapes] for md in data],
        "constants": values,
        "natural_frequencies_hz": natural,
        "exact_frequencies_hz": exact,
        "sdc_parameterisations": dict(SDC_PARAMETERISATIONS),
        "expressions": expression_text(derived),
        **section,
    })
    remember(desc, derived)
    return desc

