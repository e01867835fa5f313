"""Mode shapes of a model: its assumed shapes and the modes of its linearised system.

Assumed shapes
    ``phi_ik(s)`` of every link (``model.module.mode_shapes(s, deriv, link)``), drawn along the arm's
    arclength ``sigma`` (link i spans ``L_1 + ... + L_{i-1} <= sigma <= ... + L_i``), each labelled with
    ``f = beta^2 sqrt(EI / rho A) / (2 pi)``: for ``clamped-free`` the clamped (cantilever) frequency of
    that shape, for ``hub-exact`` the exact hub-beam frequency whose elastic part it is (with the
    link's tip load), for ``clamped-loaded`` that of the clamped link carrying its tip load. A model
    whose links have different families names them per link (``LINK_SHAPES``, :func:`family_label`).
Linearised modes
    From ``M0 = M(q = 0)`` and ``K`` (:func:`linearised_modes`), the generalised eigenproblem
    ``K v = w^2 M0 v`` with ``v = q = [theta_1..theta_n, delta_11.., delta_21.., ...]`` about the straight
    arm at rest (joints free, so one rigid-body mode per joint at 0 Hz); with gravity about the arm hanging
    at rest, with ``K`` replaced by ``K + dF/dq`` (the joints' modes are then pendulum modes); mode k's shape is the
    first-order transverse displacement of the arm (:func:`mode_deflection`): on link i,
    ``w_i(s) = Y_i + A_i s + v_i(s)`` with ``Y_1 = 0``, ``A_1 = theta_1``, ``Y_{i+1} = Y_i + A_i L_i +
    v_i(L_i)``, ``A_{i+1} = A_i + v_i'(L_i) + theta_{i+1}`` (one link: ``w(s) = theta s + sum_i phi_i(s)
    delta_i``).

Drawn shapes are scaled to ``max |w| = 1`` with a positive tip.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flmgen.errors import ModelError, ParameterError
from flmgen.plots.owned_files import atomic_file, check_replaceable, owner_comment

#: Eigenvalues ``w^2`` below this fraction of the largest are the rigid-body mode.
RIGID_TOL = 1e-12


@dataclass(frozen=True)
class LinearModes:
    """Modes of ``K v = w^2 M0 v``, ascending in frequency.

    Attributes
    ----------
    frequencies_hz : ndarray, (n_coords,)
        ``w_k / (2 pi)`` (Hz); the rigid-body mode reads 0.
    vectors : ndarray, (n_coords, n_coords)
        Column k is mode k, ``q`` (rad, m), ``M0``-normalised.
    rigid : ndarray of bool, (n_coords,)
        Which modes are the joints' modes: rigid-body (zero-frequency) modes, or with gravity the
        N_LINKS pendulum modes (the lowest).
    """

    frequencies_hz: np.ndarray
    vectors: np.ndarray
    rigid: np.ndarray

    @property
    def flexible_hz(self) -> np.ndarray:
        """The frequencies of the flexible modes (Hz), ascending."""
        return self.frequencies_hz[~self.rigid]


def require_shapes(model) -> None:
    """Raise :class:`ModelError` unless *model* has mode shapes and a stiffness matrix."""
    module = model.module
    missing = [a for a in ("mode_shapes", "stiffness", "mass_matrix") if not hasattr(module, a)]
    if missing:
        raise ModelError(
            f"model {model.name!r} has no {', '.join(missing)}, so its mode shapes cannot be drawn"
            + (" (the paper prints only the tip coefficients)" if model.name == "paper" else "")
            + "; use a derived model such as flm2 or flm2_hub"
        )


def linearised_modes(model) -> LinearModes:
    """Solve ``K v = w^2 M0 v`` at the origin (``M0 = mass_matrix(0)``, ``K = stiffness()``); with gravity
    at the equilibrium of zero joint angles (hanging) with ``K_eff = -M0 J``, ``J`` (N_COORDS, N_COORDS) the
    Jacobian of the accelerations by the coordinates there (``model.linearize``; ``K + dF/dq``).

    Raises
    ------
    ModelError
        No stiffness / mass matrix, or ``M0`` not symmetric positive definite.
    """
    import scipy.linalg

    require_shapes(model)
    n = int(model.module.N_COORDS)
    gravity = model.has_gravity
    if gravity:
        x_eq, u_eq = model.equilibrium(np.zeros(model.n_links))
        m0 = np.asarray(model.mass_matrix(x_eq[::2]), dtype=float)
        k = -m0 @ np.asarray(model.linearize(x_eq, u_eq).A, dtype=float)[1::2, ::2]  # x interleaves q, q_dot
        k = (k + k.T) / 2
    else:
        m0 = np.asarray(model.mass_matrix(np.zeros(n)), dtype=float)
        k = np.asarray(model.stiffness(), dtype=float)
    if m0.shape != (n, n) or k.shape != (n, n):
        raise ModelError(f"model {model.name!r}: M(0) {m0.shape} and K {k.shape} must be ({n}, {n})")
    try:
        w2, vecs = scipy.linalg.eigh(k, m0)
    except np.linalg.LinAlgError as exc:
        raise ModelError(f"model {model.name!r}: M(0) is not positive definite ({exc})") from exc
    scale = max(float(np.max(np.abs(w2))), 1e-300)
    if gravity:
        rigid = np.argsort(np.argsort(w2)) < model.n_links  # the N_LINKS lowest: the pendulum modes
    else:
        rigid = np.abs(w2) <= RIGID_TOL * scale
        w2 = np.where(rigid, 0.0, w2)
    if np.any(w2 < 0):
        raise ModelError(f"model {model.name!r}: K is not positive semi-definite (w^2 = {w2.min():.3g})")
    order = np.argsort(w2)
    return LinearModes(frequencies_hz=np.sqrt(w2[order]) / (2 * np.pi), vectors=vecs[:, order], rigid=rigid[order])


def mode_deflection(model, vector, n_points: int = 201) -> tuple[np.ndarray, np.ndarray]:
    """First-order transverse displacement of the arm about its straight rest shape (see the module docstring).

    Parameters
    ----------
    model : flmgen.model.loader.Model
    vector : array_like, (N_COORDS,)
        ``q = [theta_1..theta_n, delta_11.., delta_21.., ...]`` (rad, m).
    n_points : int
        Stations per link.

    Returns
    -------
    sigma : ndarray, (n_links * n_points,)
        Arclength along the arm (m); each joint appears twice (end of one link, root of the next).
    w : ndarray, (n_links * n_points,)
        Transverse displacement (m per unit of *vector*).
    """
    require_shapes(model)
    module = model.module
    n_coords = int(module.N_COORDS)
    vector = np.asarray(vector, dtype=float)
    if vector.shape != (n_coords,):
        raise ParameterError(f"mode vector must have shape ({n_coords},), got {vector.shape}")
    lay = model.layout
    q_of = lambda state: int(state) // 2  # noqa: E731 (x interleaves q and q_dot)
    y, a, offset = 0.0, 0.0, 0.0
    sig, ws = [], []
    locks = lay.locked_angles or (None,) * lay.n_links
    free = iter(lay.joint_states)   # the free joints' angles, in order (a locked joint adds none)
    for i, length in enumerate(lay.link_lengths):
        s = np.linspace(0.0, length, int(n_points))
        d = vector[[q_of(j) for j in lay.link_mode_states[i]]]
        if len(d):
            v = np.tensordot(d, np.asarray(module.mode_shapes(s, 0, i + 1), dtype=float), axes=(0, 0))
            slope = float(np.tensordot(d, np.asarray(module.mode_shapes(np.array([length]), 1, i + 1)),
                                       axes=(0, 0))[0])
        else:
            v, slope = np.zeros_like(s), 0.0
        if locks[i] is None:
            a = a + vector[q_of(next(free))]
        w = y + a * s + v
        sig.append(offset + s)
        ws.append(w)
        y, a, offset = float(w[-1]), a + slope, offset + length
    return np.concatenate(sig), np.concatenate(ws)


def _unit(w: np.ndarray) -> np.ndarray:
    """*w* scaled to max |w| = 1 with a positive last value (tip)."""
    peak = float(np.max(np.abs(w)))
    if peak == 0:
        return w
    sign = -1.0 if w[-1] < 0 else 1.0
    return sign * w / peak


def assumed_frequencies_hz(model, link: int = 1) -> list[float | None]:
    """``beta^2 sqrt(EI / rho A) / (2 pi)`` per assumed shape of *link* (1-based) (Hz), None where unknown
    (its ``PARAMS["links"]`` entry and ``LINK_MODE_SHAPES`` row)."""
    p = model.params["links"][link - 1]
    try:
        ei = float(p["youngs_modulus"]) * float(p["second_moment"])
        rho_a = float(p["density"]) * float(p["width"]) * float(p["height"])
        c = math.sqrt(ei / rho_a)
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        c = None
    shapes = getattr(model.module, "LINK_MODE_SHAPES", None)
    if shapes is None:
        return [None] * len(model.layout.link_mode_states[link - 1])
    return [None if c is None else float(beta) ** 2 * c / (2 * np.pi) for beta, _ in shapes[link - 1]]


FAMILY_NOTES = {
    "clamped-free": "cantilever eigenfunctions; f = clamped-beam frequency",
    "hub-exact": "elastic parts of the hub-beam modes; f = exact frequency",
    "clamped-loaded": "clamped link carrying its tip load; f = its exact frequency",
}


def family_label(model) -> str:
    """The model's mode family, or its links' families (``hub-exact/clamped-loaded``) when they differ."""
    per_link = tuple(getattr(model.module, "LINK_SHAPES", ()) or ())
    if len(set(per_link)) > 1:
        return "/".join(per_link)
    return model.mode_family


def frequency_table(models) -> str:
    """Plain-text table: per model and mode, linearised, published and exact frequencies (Hz)."""
    rows = [("model", "family", "mode", "linearised Hz", "NATURAL_FREQUENCIES_HZ", "exact (BVP) Hz")]
    for model in models:
        lm = linearised_modes(model)
        exact = tuple(getattr(model.module, "EXACT_FREQUENCIES_HZ", ()))
        label = "pendulum" if model.has_gravity else "rigid"
        for f in lm.frequencies_hz[lm.rigid]:
            rows.append((model.name, family_label(model), label, f"{f:.6f}" if f else "0", "-", "-"))
        for i, f in enumerate(lm.flexible_hz):
            pub = model.natural_frequencies_hz[i] if i < len(model.natural_frequencies_hz) else None
            ex = exact[i] if i < len(exact) else None
            rows.append((model.name, family_label(model), str(i + 1), f"{f:.6f}",
                         "-" if pub is None else f"{pub:.6f}", "-" if ex is None else f"{ex:.6f}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def plot_modes(models, out: str | os.PathLike, n_points: int = 201, show_rigid: bool = True,
               force: bool = False) -> Path:
    """Write a PNG: one row per model, its assumed shapes (left) and linearised modes (right).

    Parameters
    ----------
    models : sequence of flmgen.model.loader.Model
    out : path-like
        A ``.png`` file (written atomically: temporary sibling, then renamed,
        :func:`flmgen.plots.owned_files.atomic_file`). It carries
        :func:`flmgen.plots.owned_files.owner_comment` as its ``tEXt`` ``Comment``; an
        existing file without it is refused unless *force*.
    n_points : int
        Stations along the beam.
    show_rigid : bool
        Also draw the joints' modes (rigid-body, 0 Hz, straight lines; with gravity the pendulum modes), dashed.
    force : bool
        Overwrite an existing *out* that flmgen did not write.

    Raises
    ------
    ModelError
        A model without mode shapes.
    ParameterError
        *out* is not a ``.png`` file name, is a folder, or is an existing file
        flmgen did not write (without *force*).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out)
    if out.suffix.lower() != ".png":
        raise ParameterError(f"--out must end in .png, got {out.name!r}")
    if out.is_dir():
        raise ParameterError(f"--out {out} is a folder")
    if not models:
        raise ParameterError("no model given")
    check_replaceable(out, force)
    for m in models:
        require_shapes(m)
    fig = Figure(figsize=(10.0, 3.4 * len(models) + 0.4), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(models), 2, squeeze=False)
    for row, model in enumerate(models):
        _plot_row(model, axes[row], n_points, show_rigid, last=row == len(models) - 1)
    fig.tight_layout()
    with atomic_file(out, "flmgen modes", force) as tmp:
        fig.savefig(tmp, format="png", metadata={"Comment": owner_comment("flmgen modes")})
    return out


def _plot_row(model, axes, n_points: int, show_rigid: bool, last: bool) -> None:
    """One row of :func:`plot_modes`: every link's assumed shapes and the arm's rest modes."""
    ax_a, ax_l = axes
    lengths = model.layout.link_lengths
    offsets = np.concatenate(([0.0], np.cumsum(lengths)))
    module = model.module
    colour = 0
    for i, length in enumerate(lengths):
        s = np.linspace(0.0, length, n_points)
        shapes = module.LINK_MODE_SHAPES[i]
        freqs = assumed_frequencies_hz(model, link=i + 1)
        if not shapes:
            continue
        phi = np.asarray(module.mode_shapes(s, 0, i + 1), dtype=float)
        for k, (beta, _) in enumerate(shapes):
            f = "" if freqs[k] is None else f", f = {freqs[k]:.3f} Hz"
            ax_a.plot(offsets[i] + s, phi[k], color=f"C{colour % 10}", ls="-" if i % 2 == 0 else "--",
                      label=f"link {i + 1} phi{k + 1}: beta L = {float(beta) * length:.4f}{f}")
            colour += 1
    note = FAMILY_NOTES.get(family_label(model), "")
    ax_a.set_title(f"{model.name}: assumed shapes per link, {family_label(model)}" + (f"\n({note})" if note else ""),
                   fontsize=9)
    ax_a.set_ylabel("phi_ik(s) (-)")
    lm = linearised_modes(model)
    flex = 0
    rigid = 0
    for k in range(lm.vectors.shape[1]):
        sigma, w = mode_deflection(model, lm.vectors[:, k], n_points)
        w = _unit(w)
        if lm.rigid[k]:
            rigid += 1
            if show_rigid:
                what = (f"pendulum {rigid}, {lm.frequencies_hz[k]:.3f} Hz" if model.has_gravity
                        else f"rigid body {rigid}, 0 Hz")
                ax_l.plot(sigma, w, color="0.5", ls=(0, (4, 2 * rigid)), label=what)
            continue
        flex += 1
        ax_l.plot(sigma, w, color=f"C{flex - 1}", label=f"mode {flex}: {lm.frequencies_hz[k]:.3f} Hz")
    rest = "hanging straight, gravity" if model.has_gravity else "straight, joints free"
    ax_l.set_title(f"{model.name}: modes of the arm linearised at rest ({rest})\n"
                   "transverse w(sigma) along the arm, scaled to max |w| = 1", fontsize=9)
    ax_l.set_ylabel("w(sigma) (-)")
    for ax in (ax_a, ax_l):
        ax.axhline(0.0, color="k", lw=0.6)
        for joint in offsets[1:-1]:
            ax.axvline(joint, color="k", lw=0.8, ls=":")
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0.0, offsets[-1])
        ax.legend(fontsize=6, loc="best")
        if last:
            ax.set_xlabel("sigma (m) along the arm (dotted: joints)")
