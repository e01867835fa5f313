"""What the derivation of an arm depends on, and what everything in it is called.

:class:`ArmFeatures` is the derivation's whole input (the numbers never enter it: they are bound to
the named constants afterwards), so the derivation is cached on it. The naming rule is one for every
arm:

* states (:func:`state_names`): one link ``theta, theta_dot, delta1, delta1_dot, ...`` (the paper's
  names); n links ``theta1, theta1_dot, ..., thetan, thetan_dot, delta1_1, delta1_1_dot, ...``
  (delta{link}_{mode}); coordinates (:func:`coord_names`) are every other state. A locked joint i has
  no theta{i}, the others keep their numbers (joint 2 of two locked: ``theta1, theta1_dot, delta1_1, ...``).
  An elastic joint i adds its rotor angle: the first NJ coordinates are the driven ones of the free joints
  (``theta_m{i}`` for an elastic joint, where the input and the drive act, else ``theta{i}``), then the
  joint angles ``theta{i}`` of the elastic joints in order, then the modal coordinates (one link:
  ``theta_m, theta_m_dot, theta, theta_dot, delta1, ...``; every joint elastic: ``theta_m1..theta_mn,
  theta1..thetan, ...``);
* inputs (:func:`input_names`): ``tau`` (one joint), ``tau1..taun`` (a locked joint's left out); a joint
  with a DC motor is driven by its armature voltage, ``voltage`` (one joint) or ``voltage{i}``;
* outputs (:func:`output_names`, the rows of the linearisation's C): the joint angles, the normalised
  outputs y_i = alpha_i + v_i(L_i)/L_i, the tip deflections v_i(L_i), the tip position (x, y);
* constants (:func:`constant_names`), per link i and mode j <= k:

  ==================  ==================================================  ========
  ``L{i}``            link length                                         m
  ``MASS{i}``         rho A L                                             kg
  ``SR{i}``           rho A L^2 / 2                                       kg m
  ``JB{i}``           rho A L^3 / 3                                       kg m^2
  ``JH{i}``           hub inertia at joint i (turns with alpha_i)         kg m^2
  ``R0{i}``           hub radius of link i (links with one only)          m
  ``ANGLE{i}``        the fixed angle of a locked joint i                 rad
  ``MH{i}``           joint mass at joint i (tip of link i-1), i >= 2     kg
  ``S0_{i}_{k}``      rho A int phi_k ds                                  kg
  ``S_{i}_{k}``       rho A int s phi_k ds                                kg m
  ``TIP_{i}_{k}``     phi_k(L)                                            1
  ``SLOPE_{i}_{k}``   phi_k'(L)                                           1/m
  ``M_{i}_{j}_{k}``   rho A int phi_j phi_k ds                            kg
  ``K_{i}_{j}_{k}``   EI int phi_j'' phi_k'' ds                           N/m
  ``D_{i}_{j}_{k}``   damping (modal: j = k only; Kelvin-Voigt: c K)      N s/m
  ``FS_{i}_{j}_{k}``  P_jk(L) = int phi_j' phi_k' ds (foreshortening)     1/m
  ``G_{i}_{j}_{k}``   rho A int s P_jk ds = rho A int (L^2 - s^2)/2       kg
                      phi_j' phi_k' ds
  ``TG_{i}_{j}_{k}``  rho A int P_jk ds = rho A int (L - s) phi_j'        kg/m
                      phi_k' ds (gravity, a link i >= 2 or a hub radius)
  ``FV_{i}_{j}_{k}_   rho A int P_jk phi_l ds (j <= k; the name ends      kg/m
  {l}``               in the index l of phi)
  ``FF_{i}_{j}_{k}_   rho A int P_jk P_lm ds (j <= k, l <= m,             kg/m^2
  {l}_{m}``           (j, k) <= (l, m))
  ``KJ{i}``           stiffness of elastic joint i                        N m/rad
  ``CJ{i}``           its damping                                         N m s/rad
  ``JR{i}``           its rotor inertia (turns with theta_m_i)            kg m^2
  ``BV{i}``           viscous friction of joint i                         N m s/rad
  ``TC{i}``           Coulomb friction of joint i                         N m
  ``EPS{i}``          its smoothing rate: -TC tanh(theta'/EPS)            rad/s
  ``KM{i}``           motor gain n K_t / R of joint i                     N m/V
  ``KE{i}``           motor back-emf n K_b (torque KM (V - KE theta'))    V s/rad
  ``MP``, ``JP``      payload mass at the last tip, its inertia           kg, kg m^2
  ``PA``, ``PB``      payload centre of mass in the tip frame (offset)    m
  ``GRAV``            gravitational acceleration                          m/s^2
  ==================  ==================================================  ========

  with P_jk(s) = int_0^s phi_j' phi_k' dxi (1/m), so that the axial shortening of a point at s is
  u_f(s) = delta^T P(s) delta / 2 (foreshortening: FS, G, TG, FV, FF; the kinetic energy of
  :mod:`flmgen.derive.dynamics.kinetic`).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from flmgen.derive.spec.arm import ArmFeatures
from flmgen.errors import DerivationError

#: the damping kinds of a link (None: undamped)
DAMPING_KINDS = (None, "modal", "kelvin_voigt")


def check_features(features: ArmFeatures) -> None:
    """Raise :class:`DerivationError` when *features* describe no arm this derivation can build."""
    modes = features.modes
    if not isinstance(modes, tuple) or not modes or not all(isinstance(m, int) and m >= 0 for m in modes):
        raise DerivationError(f"modes must be a non-empty tuple of counts >= 0, got {modes!r}")
    n = len(modes)
    if any(not isinstance(i, int) or not 2 <= i <= n for i in features.joint_mass):
        raise DerivationError(f"joint masses sit at joints 2..{n}, got {features.joint_mass!r}")
    if features.damping and len(features.damping) != n:
        raise DerivationError(f"damping needs one entry per link ({n}), got {features.damping!r}")
    for what in ("viscous_friction", "coulomb_friction", "motor", "elastic", "joint_damping"):
        if any(not isinstance(i, int) or not 1 <= i <= n for i in getattr(features, what)):
            raise DerivationError(f"{what} sits at joints 1..{n}, got {getattr(features, what)!r}")
    if not set(features.joint_damping) <= set(features.elastic):
        raise DerivationError(f"joint damping needs an elastic joint, got {features!r}")
    if tuple(sorted(features.elastic)) != features.elastic:
        raise DerivationError(f"elastic joints must be listed in order, got {features.elastic!r}")
    if any(kind not in DAMPING_KINDS for kind in features.damping):
        raise DerivationError(f"damping kinds are {DAMPING_KINDS}, got {features.damping!r}")
    if any(not isinstance(i, int) or not 1 <= i <= n for i in features.hub_radius):
        raise DerivationError(f"hub radii belong to links 1..{n}, got {features.hub_radius!r}")
    if any(not isinstance(i, int) or not 1 <= i <= n for i in features.locked):
        raise DerivationError(f"locked joints are joints 1..{n}, got {features.locked!r}")
    driven = ("viscous_friction", "coulomb_friction", "motor", "elastic")
    if any(set(getattr(features, what)) & set(features.locked) for what in driven):
        raise DerivationError(f"a locked joint has no drive (friction, motor, elastic joint), got {features!r}")
    if features.payload_offset and not features.payload_mass:
        raise DerivationError("a payload offset needs a payload mass")


def link_damping(features: ArmFeatures, link: int) -> str | None:
    """The damping kind of *link* (1-based)."""
    return features.damping[link - 1] if features.damping else None


def state_names(modes: tuple[int, ...], locked: tuple[int, ...] = (), elastic: tuple[int, ...] = ()) -> tuple[str, ...]:
    """State names, each coordinate followed by its rate (see the module docstring); the locked joints
    (1-based) have none, the others keep their joint's number; the joints *elastic* (1-based) add their
    rotor angles."""
    one = len(modes) == 1

    def joint(i: int, rotor: bool) -> list[str]:
        name = ("theta_m" if rotor else "theta") + ("" if one else str(i))
        return [name, f"{name}_dot"]

    out: list[str] = []
    for i in range(1, len(modes) + 1):
        if i not in locked:
            out += joint(i, i in elastic)
    for i in elastic:
        out += joint(i, False)
    for i, m in enumerate(modes, 1):
        for k in range(1, m + 1):
            name = f"delta{k}" if one else f"delta{i}_{k}"
            out += [name, f"{name}_dot"]
    return tuple(out)


def coord_names(modes: tuple[int, ...], locked: tuple[int, ...] = (), elastic: tuple[int, ...] = ()) -> tuple[str, ...]:
    """Generalised-coordinate names: the driven coordinates of the free joints (the rotor angle of an
    elastic joint, else the joint angle), the joint angles of the elastic joints, then the modal
    coordinates link by link."""
    return state_names(modes, locked, elastic)[::2]


def joint_coordinates(n_links: int, locked: tuple[int, ...] = (), elastic: tuple[int, ...] = ()
                      ) -> tuple[tuple[int | None, ...], tuple[int | None, ...], tuple[int, ...]]:
    """(joints, driven, rotors): per joint (NL,) the index in q of its angle theta_i and of its driven
    coordinate (the rotor angle of an elastic joint, else theta_i; both None for a locked joint), and the
    index of each elastic joint's rotor angle theta_m_i (in the order of *elastic*). The driven coordinate
    of the k-th free joint is q[k], where its input acts."""
    free = [i for i in range(1, n_links + 1) if i not in locked]
    nj = len(free)
    driven = tuple(free.index(i) if i in free else None for i in range(1, n_links + 1))
    joints = tuple(None if d is None else (nj + elastic.index(i) if i in elastic else d)
                   for i, d in enumerate(driven, 1))
    return joints, driven, tuple(driven[i - 1] for i in elastic)


def input_names(modes: tuple[int, ...], locked: tuple[int, ...] = (), motor: tuple[int, ...] = ()) -> tuple[str, ...]:
    """Input names, one per free joint (none for one locked link): the torque ``tau`` (one joint),
    ``tau{i}`` for each free joint i of a chain; the armature voltage ``voltage`` (one joint),
    ``voltage{i}`` of a joint with a motor (1-based indices *motor*)."""
    n = len(modes)
    if n == 1:
        return () if locked else ("voltage",) if motor else ("tau",)
    return tuple(f"voltage{i}" if i in motor else f"tau{i}" for i in range(1, n + 1) if i not in locked)


def output_names(modes: tuple[int, ...], locked: tuple[int, ...] = ()) -> tuple[str, ...]:
    """Names of the rows of the linearisation's C: free joint angles, y_i, tip deflections, tip x and y."""
    n = len(modes)
    if n == 1:
        return ("y", "tip_deflection", "tip_x", "tip_y") if locked else ("theta", "y", "tip_deflection", "tip_x", "tip_y")
    rng = range(1, n + 1)
    return (tuple(f"theta{i}" for i in rng if i not in locked) + tuple(f"y{i}" for i in rng)
            + tuple(f"tip_deflection{i}" for i in rng) + ("tip_x", "tip_y"))


def constant_names(features: ArmFeatures) -> list[str]:
    """Names of the arm's constants (their values are bound in the description), in a fixed order."""
    out = []
    for i, m in enumerate(features.modes, 1):
        out += [f"L{i}", f"MASS{i}", f"SR{i}", f"JB{i}", f"JH{i}"]
        if i in features.joint_mass:
            out.append(f"MH{i}")
        if i in features.hub_radius:
            out.append(f"R0{i}")
        if i in features.locked:
            out.append(f"ANGLE{i}")
        kind = link_damping(features, i)
        for k in range(1, m + 1):
            out += [f"S0_{i}_{k}", f"S_{i}_{k}", f"TIP_{i}_{k}", f"SLOPE_{i}_{k}"]
            for j in range(k, m + 1):
                out += [f"M_{i}_{k}_{j}", f"K_{i}_{k}_{j}"]
                if features.foreshortening:
                    out += [f"FS_{i}_{k}_{j}", f"G_{i}_{k}_{j}"]
                    out += [f"TG_{i}_{k}_{j}"] if features.gravity or i >= 2 or i in features.hub_radius else []
                if kind == "kelvin_voigt":
                    out.append(f"D_{i}_{k}_{j}")
            if kind == "modal":
                out.append(f"D_{i}_{k}_{k}")
        if features.foreshortening:
            out += foreshortening_names(i, m)
        out += drive_names(features, i)
    if features.payload_mass:
        out.append("MP")
    if features.payload_inertia:
        out.append("JP")
    if features.payload_offset:
        out += ["PA", "PB"]
    if features.gravity:
        out.append("GRAV")
    return out


def drive_names(features: ArmFeatures, link: int) -> list[str]:
    """The constants of joint *link*'s drive (module docstring)."""
    out = [f"KJ{link}", f"JR{link}"] if link in features.elastic else []
    out += [f"CJ{link}"] if link in features.joint_damping else []
    out += [f"BV{link}"] if link in features.viscous_friction else []
    out += [f"TC{link}", f"EPS{link}"] if link in features.coulomb_friction else []
    return out + ([f"KM{link}", f"KE{link}"] if link in features.motor else [])


def foreshortening_names(link: int, n_modes: int) -> list[str]:
    """The names of the FV and FF constants of *link* with *n_modes* modes (module docstring)."""
    pairs = [(j, k) for j in range(1, n_modes + 1) for k in range(j, n_modes + 1)]
    fv = [f"FV_{link}_{j}_{k}_{m}" for j, k in pairs for m in range(1, n_modes + 1)]
    ff = [f"FF_{link}_{j}_{k}_{r}_{m}" for a, (j, k) in enumerate(pairs) for r, m in pairs[a:]]
    return fv + ff


@dataclass(frozen=True)
class ArmSymbols:
    """The sympy symbols of an arm (all real).

    Attributes
    ----------
    n_links : int
    modes : tuple of int, (NL,)
    q, qd, qdd : tuple of Symbol, (NQ,)
        Coordinates (joint angles first), rates, accelerations (``NAME_ddot``).
    x : tuple of Symbol, (NS,)
        The state, q_k and q'_k interleaved.
    tau : tuple of Symbol, (NL,)
        The inputs (joint torques, or armature voltages of the joints with a motor).
    constants : dict of str -> Symbol
    link_deltas : tuple of tuple of int, (NL,)
        Per link, the indices into q of its modal coordinates.
    joints : tuple of (int or None), (NL,)
        Per joint, the index into q of its angle theta_i (None: locked, its angle the constant
        ``ANGLE{i}``; :func:`joint_coordinates`).
    driven : tuple of (int or None), (NL,)
        Per joint, the index into q of its driven coordinate (the rotor angle of an elastic joint, else
        theta_i; None: locked), where its input and drive act.
    rotors : tuple of int
        The index into q of each elastic joint's rotor angle.
    q_eq : tuple of Symbol, (NQ,)
        An equilibrium's coordinates (``NAME_eq``), for the SDC about it.
    """

    n_links: int
    modes: tuple[int, ...]
    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    qdd: tuple[sp.Symbol, ...]
    x: tuple[sp.Symbol, ...]
    tau: tuple[sp.Symbol, ...]
    constants: dict[str, sp.Symbol]
    link_deltas: tuple[tuple[int, ...], ...]
    q_eq: tuple[sp.Symbol, ...]
    joints: tuple[int | None, ...] = ()
    driven: tuple[int | None, ...] = ()
    rotors: tuple[int, ...] = ()

    @property
    def n_modes(self) -> int:
        return sum(self.modes)

    @property
    def n_joints(self) -> int:
        """Number of free joints NJ (their driven coordinates q[:NJ], the inputs)."""
        return sum(j is not None for j in self.joints)


def make_symbols(features: ArmFeatures) -> ArmSymbols:
    """The symbols of the arm of *features*, named by the one rule (module docstring)."""
    names = state_names(features.modes, features.locked, features.elastic)
    x = tuple(sp.Symbol(nm, real=True) for nm in names)
    q, qd = x[::2], x[1::2]
    n = len(features.modes)
    joints, driven, rotors = joint_coordinates(n, features.locked, features.elastic)
    link_deltas, k0 = [], n - len(features.locked) + len(rotors)
    for m in features.modes:
        link_deltas.append(tuple(range(k0, k0 + m)))
        k0 += m
    return ArmSymbols(
        n_links=n, modes=tuple(features.modes), q=q, qd=qd,
        qdd=tuple(sp.Symbol(f"{s.name}_ddot", real=True) for s in q), x=x,
        tau=tuple(sp.Symbol(nm, real=True) for nm in input_names(features.modes, features.locked, features.motor)),
        constants={nm: sp.Symbol(nm, real=True) for nm in constant_names(features)},
        link_deltas=tuple(link_deltas), q_eq=tuple(sp.Symbol(f"{s.name}_eq", real=True) for s in q),
        joints=joints, driven=driven, rotors=rotors)
