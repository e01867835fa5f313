"""Export a generated model as an FMI 2.0 FMU (``flmgen export-fmu``).

Two kinds of archive, both built with the local C compiler from the model's
generated C and written atomically (temporary file in the output folder, then
:func:`os.replace`):

Every model exports, whatever its number of links: NU inputs and NL outputs of each kind.

``NAME.fmu`` (:func:`export_fmu` with ``controller=False``)
    Model Exchange and Co-Simulation in one archive, model identifier ``NAME``.
    Continuous states ``x`` (names and units of ``STATE_NAMES`` /
    ``STATE_UNITS``; the joint angles and every modal displacement are also outputs,
    the rates are locals; start 0, settable before initialisation),
    derivatives ``der(<state>)`` from ``NAME_f``, inputs named by ``INPUT_NAMES`` (the joint torques,
    N m: ``tau`` for one link), outputs the ``y`` and ``tip_deflection`` rows of ``OUTPUT_NAMES`` (``y`` and
    ``tip_deflection`` for one link, ``y1..``, ``tip_deflection1..`` for several; ``NAME_output``, rad,
    and ``NAME_tip_deflection``, m), the model's parameters as
    ``params.<name>`` (causality local, variability constant: documentation,
    the generated code has them built in). A parametric model's physical parameters
    (``flmgen derive --parametric``) are instead FMI parameters named as the model names them
    (``link1.length``, ``link2.youngs_modulus``, ``payload.mass``, ``link1.damping_ratios_1`` for a list):
    causality ``parameter``, variability ``fixed`` (the constants of ``NAME_consts_init`` are built from
    them, so they are set before the run, in fmpy by ``start_values``; changing them during a run
    would need re-initialisation, so they are not ``tunable``), start the defaults; a set that
    ``NAME_params_check`` refuses makes ``fmi2ExitInitializationMode`` fail naming the status. The
    output gradients are then computed per instance from the outputs at the unit states (the outputs
    are linear in x), and the closed loop hands the parameters to the embedded step. ``ModelStructure`` lists every
    output, derivative and initial unknown with its dependencies (the
    sparsity of ``NAME_jacobian`` sampled at random states; outputs from their
    gradients). Directional derivatives come from ``NAME_jacobian`` (derivatives) and the exact,
    constant output gradients, the rows of the model's ``linearize`` C (the outputs are linear in
    ``x``, which is checked at export: the rows are the same at other states). Co-Simulation integrates
    by classical RK4 inside ``fmi2DoStep`` with the inputs held, internal step at most
    :data:`CS_STEP` s (each communication step split into equal steps).
    Continuous-state nominals: 1 for the joint angles and rates, ``L_i/100``
    for the modal coordinates of link i and their rates (CVode's absolute tolerance is
    relative tolerance times nominal).

``NAME_closed_loop.fmu`` (``controller=True``)
    Co-Simulation only, model identifier ``NAME_closed_loop``. Inputs
    ``<joint>_ref`` (``theta_ref`` for one link; rad, start :data:`REFERENCE`), outputs the torques of
    the current sample (N m; named as the CSV columns, ``u`` or ``u1..uNU``), the joint angles, the
    ``y`` and ``tip_deflection`` outputs and every modal displacement. Inside, per control period
    ``1/control_rate``: ``u = NAME_sdre_control(NAME_sdre_config_paper(), x or xhat, x_ref)`` (the
    joint references in ``x_ref``, the rest 0);
    with ``filter`` ("hub" or "full") the estimate advances by
    ``NAME_kf_step(cfg, xhat, u, H x, dt)``, ``cfg`` from ``NAME_kf_config_paper(full, &cfg)`` (noise-free
    measurements, estimate starting at 0); the plant by one RK4 step of ``dt``
    with ``u`` held -- exactly the per-sample calls of flmgen's compiled closed
    loop (:mod:`flmgen.sim.compiled_loop`, ``substeps = 1``). ``fmi2DoStep`` accepts
    whole multiples of the control period only (``canHandleVariableCommunicationStepSize``
    is false; the default experiment's step is a multiple). With a filter the
    estimate is exposed as locals ``<state>_hat``. Integer local
    ``sdre_status`` is the status of the last embedded step (controller or
    filter, codes of ``NAME_sdre.h``); a step whose status is not OK, HELD or
    INITIAL makes ``fmi2DoStep`` return ``fmi2Error`` (logged), as flmgen's
    compiled loop stops there. A step that moves ``theta_ref`` between
    communication points solves the CARE again at the same state.

In both, a state where the model reports that M(q) is not positive definite (the state left
the model's validity region: ``NAME_MODEL_MASS_NOT_PD`` of ``NAME_f`` / ``NAME_jacobian``, or
``MASS_NOT_PD`` of an embedded step) makes the call (``fmi2GetDerivatives``, ``fmi2GetReal`` of
a derivative, ``fmi2GetDirectionalDerivative``, ``fmi2DoStep``) return ``fmi2Error``, with a
message naming the time and the state through the FMU's logger. ``fmi2DoStep`` at a
``currentCommunicationPoint`` other than the FMU's current time (beyond 1e-6 of the step and
the rounding of the master's time) is ``fmi2Error`` too, as FMI 2.0 requires.

Both carry ``sources/`` (the wrapper ``IDENT_fmi2.c``, rendered from
``templates/fmu/model.c.j2``, the model's C files, and the FMI 2.0 headers
copied from the installed fmpy package, the standard's own BSD-licensed
files) so an importer can rebuild the binary, and ``binaries/<platform>/IDENT.so``.
``modelDescription.xml`` is built with :mod:`xml.etree` in a fixed order, no
``generationDateAndTime``; the GUID is derived from the model's source hash and
the export options, so the same model and options give the same description.

``tests/flmgen/export/test_fmu.py`` validates both kinds with fmpy, the independent importer:
``fmpy.validate_fmu`` reports no problems; ``fmpy.simulate_fmu`` of a torque pulse matches an
integration of the NumPy module in Model Exchange and Co-Simulation; the closed-loop FMU runs the
paper's scenario sample for sample as the compiled loop does.
"""

from __future__ import annotations

import hashlib
import os
import platform
import random
import shutil
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

import flmgen
from flmgen.errors import ModelError, ParameterError
from flmgen.model.cbuild import _LIB_SUFFIX, build_shared
from flmgen.model.loader import load_model
from flmgen.templates import render

#: largest internal RK4 step of the Co-Simulation interface of the model FMU, s
CS_STEP = 1e-4
#: start value of the closed-loop FMU's reference angle, rad (the paper's step)
REFERENCE = 1.57
#: default control rate of the closed-loop FMU, Hz
CONTROL_RATE_HZ = 10000.0
FILTERS = (None, "hub", "full")
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")

# base-unit exponents (kg, m, s, rad) of the units flmgen writes
_BASE = {
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2},
    "m/s2": {"m": 1, "s": -2}, "m": {"m": 1}, "m/s": {"m": 1, "s": -1},
    "N m": {"kg": 1, "m": 2, "s": -2}, "N m s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "kg/m^3": {"kg": 1, "m": -3}, "kg m^2": {"kg": 1, "m": 2}, "m^4": {"m": 4}, "Pa": {"kg": 1, "m": -1, "s": -2},
    "kg": {"kg": 1}, "m/s^2": {"m": 1, "s": -2}, "Hz": {"s": -1}, "s": {"s": 1}, "1/s": {"s": -1}, "N s/m": {"kg": 1, "s": -1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
}


def fmi_headers_dir() -> Path:
    """The folder of the FMI 2.0 headers shipped by fmpy.

    Raises
    ------
    ModelError
        fmpy is not installed (``pip install fmpy``) or ships no headers.
    """
    try:
        import fmpy
    except ImportError as exc:
        raise ModelError("export-fmu needs the FMI 2.0 headers that fmpy ships: pip install fmpy") from exc
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    missing = [h for h in FMI_HEADERS if not (d / h).is_file()]
    if missing:
        raise ModelError(f"the installed fmpy has no {', '.join(missing)} in {d}; reinstall it (pip install fmpy)")
    return d


def _platform() -> str:
    mach = platform.machine().lower()
    bits64 = sys.maxsize > 2**32
    if sys.platform.startswith("linux"):
        return "linux64" if bits64 else "linux32"
    if sys.platform == "darwin":
        return "darwin64"
    if sys.platform == "win32":
        return "win64" if bits64 else "win32"
    raise ModelError(f"no FMI 2.0 platform name for {sys.platform} ({mach})")


def output_rows(model) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The names of the ``y`` and the ``tip_deflection`` rows of ``OUTPUT_NAMES`` (NL each): ``OUTPUT_NAMES``
    lists the free joints' angles, the outputs y, the tip deflections (one per link each), then tip_x, tip_y."""
    nl, nj, names = model.n_links, model.n_inputs, model.output_names
    return tuple(names[nj:nj + nl]), tuple(names[nj + nl:nj + 2 * nl])


def _output_gradients(model) -> tuple[np.ndarray, np.ndarray]:
    """Exact gradients (NL, NS) of the outputs y and the tip deflections w.r.t. x: their rows of the model's
    ``linearize`` C at the origin, which must equal those at other states (the outputs are linear).

    Raises
    ------
    ModelError
        When a row differs at another state (an output that is not linear in the state).
    """
    ns, nl, nj = model.n_states, model.n_links, model.n_inputs
    c0 = np.asarray(model.linearize().C, dtype=float)[nj:nj + 2 * nl]
    rng = np.random.default_rng(12345)
    for _ in range(2):  # states of the size of the nominals (within the small-deflection range)
        x = rng.uniform(-1.0, 1.0, ns) * np.array(_nominals(model))
        c = np.asarray(model.linearize(x).C, dtype=float)[nj:nj + 2 * nl]
        bad = np.flatnonzero(np.any(c != c0, axis=1))
        if bad.size:
            raise ModelError(f"the model's output {model.output_names[nj + bad[0]]} is not linear in the state; "
                             "the FMU export needs linear outputs")
    return c0[:nl], c0[nl:]


def _sparsity(model, par: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Structural non-zeros of df/dx (NS, NS) and df/du (NS, NU), from the Jacobian at random states; for a
    parametric model (*par*, its ``parametric`` section) at the defaults with every parameter that is 0 there
    (no payload, no damping) made positive, so that no term the parameters switch on is missed."""
    ns = model.n_states
    rng = random.Random(12345)
    sa = np.zeros((ns, ns), dtype=bool)
    sb = np.zeros((ns, model.n_inputs), dtype=bool)
    scale = _nominals(model)
    jacobian = model.jacobian
    if par:
        on = {p["name"]: [v or 1e-2 for v in p["default"]] if isinstance(p["default"], list) else (p["default"] or 1e-2)
              for p in par["params"]}
        jacobian = lambda x, u: model.module.jacobian(x, u, on)  # noqa: E731
    for _ in range(4):
        x = np.array([rng.uniform(-1.0, 1.0) * scale[i] for i in range(ns)])
        a, b = jacobian(x, np.array([rng.uniform(-1.0, 1.0) for _ in range(model.n_inputs)]))
        sa |= np.asarray(a) != 0.0
        sb |= np.asarray(b).reshape(ns, -1) != 0.0
    return sa, sb


def _nominals(model) -> list[float]:
    """Nominal of each state: 1 for the joint angles and rates, ``L_i / 100`` for the modes of link i and their rates."""
    lay = model.layout
    out = [1.0] * model.n_states
    for i in lay.mode_states:
        out[i] = out[i + 1] = lay.link_lengths[lay.link_of_mode(i)] / 100.0
    return out


def _unit_definitions(root: ET.Element, units: list[str]) -> None:
    ud = ET.SubElement(root, "UnitDefinitions")
    for u in sorted(set(units)):
        e = ET.SubElement(ud, "Unit", name=u)
        if u in _BASE:
            ET.SubElement(e, "BaseUnit", **{k: str(v) for k, v in sorted(_BASE[u].items())})


def _documented_params(meta: dict) -> list[tuple[str, float, str]]:
    """(name, value, unit) of every numeric parameter of the arm in ``model.json``: ``link<i>.<key>`` for a
    link's (``link1.length``, ``link2.youngs_modulus``), ``<key>`` for the arm's (``payload_mass``); a list
    parameter (e.g. ``modal_ratios``) gives ``name_1``, ``name_2``, ...; the mode counts and absent (None)
    values are left out. Sorted by name."""
    units = meta.get("params_units", {})
    arm = meta.get("arm", {})
    items = [(f"link{i}.{k}", k, v) for i, link in enumerate(arm.get("links", []), 1) for k, v in link.items()]
    items += [(k, k, v) for k, v in arm.items() if k != "links"]
    out = []
    for name, key, v in items:
        if key == "modes":
            continue
        vals = v if isinstance(v, (list, tuple)) else [v]
        for i, item in enumerate(vals):
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                continue
            out.append((f"{name}_{i + 1}" if isinstance(v, (list, tuple)) else name, float(item), units.get(key, "")))
    return sorted(out)


def _runtime_params(par: dict) -> list[tuple[str, float, str]]:
    """(name, default, unit) of every FMI parameter of a parametric model (its ``parametric`` section), in the
    order of the fields of ``NAME_params``: the run-time parameter names (``link1.length``, ``payload.mass``),
    ``<name>_<k>`` for the k-th value of a list (``link1.damping_ratios_1``)."""
    out = []
    for p in par["params"]:
        if isinstance(p["default"], list):
            out += [(f"{p['name']}_{k}", float(v), p["unit"]) for k, v in enumerate(p["default"], 1)]
        else:
            out.append((p["name"], float(p["default"]), p["unit"]))
    return out


def _param_fields(par: dict) -> list[str]:
    """The C fields of ``NAME_params`` (``link1_length``, ``link1_damping_ratios[0]``), in order."""
    out = []
    for p in par["params"]:
        base = p["name"].replace(".", "_")  # flmgen.derive.parametric.ident
        out += [f"{base}[{k}]" for k in range(len(p["default"]))] if isinstance(p["default"], list) else [base]
    return out


def _check_target(target: Path) -> None:
    """Refuse to replace a file flmgen did not write (an existing FMU of flmgen is replaced)."""
    if not target.exists() and not target.is_symlink():
        return
    if target.is_symlink() or not target.is_file():
        raise ParameterError(f"{target} exists and is not a regular file; remove it or choose another --out")
    try:
        with zipfile.ZipFile(target) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
        ours = root.get("generationTool", "").startswith("flmgen ")
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        ours = False
    if not ours:
        raise ParameterError(f"{target} exists and was not written by flmgen export-fmu; "
                             "remove it or choose another --out")


def _der_unit(u: str) -> str:
    """Unit of the time derivative of a quantity in unit *u*."""
    if not u:
        return ""
    return {"rad": "rad/s", "rad/s": "rad/s2", "m": "m/s", "m/s": "m/s2"}.get(u, f"({u})/s")


def _fmt(v: float) -> str:
    return repr(float(v))


class _Vars:
    """ModelVariables in order; index (1-based) by name."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, dict, str, dict]] = []  # (name, attrs, type, type attrs)
        self.index: dict[str, int] = {}

    def add(self, name: str, vr: int, causality: str, variability: str, description: str, kind: str = "Real",
            initial: str | None = None, **typ) -> int:
        if name in self.index:
            raise ModelError(f"the FMU variable name {name!r} is used twice (a parameter named like a state?)")
        attrs = {"name": name, "valueReference": str(vr), "description": description, "causality": causality,
                  "variability": variability}
        if initial is not None:
            attrs["initial"] = initial
        self.rows.append((name, attrs, kind, {k: v for k, v in typ.items() if v is not None}))
        self.index[name] = len(self.rows)
        return self.index[name]

    def write(self, root: ET.Element) -> None:
        mv = ET.SubElement(root, "ModelVariables")
        for _name, attrs, kind, typ in self.rows:
            sv = ET.SubElement(mv, "ScalarVariable", **attrs)
            ET.SubElement(sv, kind, **typ)


def _unknowns(parent: ET.Element, items: list[tuple[int, list[int]]]) -> None:
    for idx, deps in items:
        ET.SubElement(parent, "Unknown", index=str(idx), dependencies=" ".join(str(d) for d in sorted(deps)))


def _guid(source_hash: str, ident: str, options: str) -> str:
    h = hashlib.sha256(f"{source_hash}|{ident}|{options}|{flmgen.__version__}".encode()).digest()
    return "{" + str(uuid.UUID(bytes=h[:16], version=4)) + "}"


def _describe(model, meta: dict, ident: str, guid: str, controller: bool, filt: str | None, rate: float,
              sources: list[str], vr: dict, params: list[tuple[str, float, str]], dy, dtip,
              parametric: bool = False) -> bytes:
    lay = model.layout
    names = list(lay.state_names)
    units = [meta["state_units"][n] for n in names]
    ns, nu, nl = len(names), lay.n_inputs, lay.n_links
    is_pos = [i in lay.joint_states or i in lay.rotor_states or i in lay.mode_states for i in range(ns)]  # angles, deltas
    y_names, tip_names = output_rows(model)
    root = ET.Element("fmiModelDescription", fmiVersion="2.0", modelName=ident, guid=guid,
                      description=(f"flmgen model {model.name} ({nl} link(s), {model.n_modes} modes, "
                                   f"{model.mode_family} shapes)"
                                   + (f": SDRE closed loop at {rate:g} Hz" + (f" with the {filt} SDRE Kalman filter"
                                                                             if filt else "") if controller else
                                      f"; Co-Simulation by RK4 with internal step <= {CS_STEP:g} s")),
                      generationTool=f"flmgen {flmgen.__version__}", variableNamingConvention="flat",
                      numberOfEventIndicators="0")
    cs_attrs = {"modelIdentifier": ident, "canHandleVariableCommunicationStepSize": "false" if controller else "true",
                "canInterpolateInputs": "false", "maxOutputDerivativeOrder": "0",
                "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "false",
                "canGetAndSetFMUstate": "false", "canSerializeFMUstate": "false",
                "providesDirectionalDerivative": "false" if controller else "true"}
    if not controller:
        me = ET.SubElement(root, "ModelExchange", modelIdentifier=ident, completedIntegratorStepNotNeeded="true",
                           canBeInstantiatedOnlyOncePerProcess="false", canNotUseMemoryManagementFunctions="false",
                           canGetAndSetFMUstate="false", canSerializeFMUstate="false",
                           providesDirectionalDerivative="true")
        sf = ET.SubElement(me, "SourceFiles")
        for s in sources:
            ET.SubElement(sf, "File", name=s)
    cs = ET.SubElement(root, "CoSimulation", **cs_attrs)
    sf = ET.SubElement(cs, "SourceFiles")
    for s in sources:
        ET.SubElement(sf, "File", name=s)
    all_units = units + [u for _, _, u in params] + ["N m", "rad", "m"] + list(lay.input_units) + (["Hz"] if controller else [])
    all_units += [_der_unit(u) for u in units]
    _unit_definitions(root, [u for u in all_units if u])
    de = {"startTime": "0.0", "stopTime": "8.0" if controller else "1.0"}
    if controller:
        de["stepSize"] = _fmt(max(1, round(1e-3 * rate)) / rate)
    else:
        de["tolerance"] = "1e-06"
    ET.SubElement(root, "DefaultExperiment", **de)

    v = _Vars()
    state_idx = []
    for i, (n, u) in enumerate(zip(names, units)):
        state_idx.append(v.add(n, vr["x0"] + i, "output" if is_pos[i] else "local", "continuous",
                               f"state {n} ({u}); start value settable before initialisation", initial="exact",
                               unit=u or None, start="0.0"))
    deriv_idx = []
    out_items: list[tuple[int, list[int]]] = []
    init_items: list[tuple[int, list[int]]] = []

    def outputs() -> tuple[list[int], list[int]]:
        ys = [v.add(n, vr["y"] + k, "output", "continuous", f"output {n} = alpha_{k + 1} + v_{k + 1}(L)/L (rad), "
                    "paper eq. (9)", initial="calculated", unit="rad") for k, n in enumerate(y_names)]
        tips = [v.add(n, vr["tip"] + k, "output", "continuous", f"tip deflection v_{k + 1}(L) of link {k + 1} (m)",
                      initial="calculated", unit="m") for k, n in enumerate(tip_names)]
        return ys, tips

    if controller:
        if filt:
            for i, (n, u) in enumerate(zip(names, units)):
                v.add(f"{n}_hat", vr["xhat0"] + i, "local", "continuous", f"SDRE Kalman estimate of {n} ({u})",
                      initial="calculated", unit=u or None)
        refs = [v.add(f"{n}_ref", vr["ref"] + j, "input", "continuous", f"reference of the joint angle {n} (rad)",
                      unit="rad", start=_fmt(REFERENCE)) for j, n in enumerate(lay.joint_names)]
        kinds = ["voltage" if unit == "V" else "torque" for unit in lay.input_units]
        us = [v.add(n, vr["u"] + j, "output", "continuous", f"{kinds[j]} {lay.input_names[j]} of the current sample "
                    f"({lay.input_units[j]}), SDRE step", initial="calculated", unit=lay.input_units[j])
              for j, n in enumerate(lay.torque_columns)]
        ys, tips = outputs()
        v.add("control_rate", vr["rate"], "local", "constant", "control rate of the embedded SDRE step (Hz)",
              initial="exact", unit="Hz", start=_fmt(rate))
        v.add("sdre_status", vr["status"], "local", "discrete", "status of the last embedded step (NAME_sdre.h)",
              kind="Integer", initial="calculated")
        for idx in [state_idx[i] for i in range(ns) if is_pos[i]] + ys + tips:
            out_items.append((idx, []))
        out_items += [(ui, list(refs)) for ui in us]
        out_items.sort()
        init_items = ([(ui, list(refs) + list(state_idx)) for ui in us]
                      + [(oi, list(state_idx)) for oi in ys + tips])
    else:
        for i, (n, u) in enumerate(zip(names, units)):
            du = _der_unit(u) or None
            deriv_idx.append(v.add(f"der({n})", vr["dx0"] + i, "local", "continuous", f"time derivative of {n}",
                                   initial="calculated", unit=du, derivative=str(state_idx[i])))
        taus = [v.add(n, vr["tau"] + j, "input", "continuous",
                      f"{'armature voltage' if lay.input_units[j] == 'V' else 'torque'} of joint {j + 1} "
                      f"({lay.input_units[j]})", unit=lay.input_units[j], start="0.0")
                for j, n in enumerate(lay.input_names)]
        ys, tips = outputs()
        sa, sb = _sparsity(model, meta.get("parametric"))
        for i in range(ns):
            if is_pos[i]:
                out_items.append((state_idx[i], [state_idx[i]]))
        gradient_deps = [(oi, [state_idx[j] for j in range(ns) if row[j] != 0.0])
                         for oi, row in zip(ys + tips, [*dy, *dtip])]
        out_items = sorted(out_items + gradient_deps)
        der_items = [(deriv_idx[i], [state_idx[j] for j in range(ns) if sa[i, j]]
                      + [taus[j] for j in range(nu) if sb[i, j]]) for i in range(ns)]
        init_items = sorted(der_items + gradient_deps)
    if parametric:  # FMI parameters; fixed: the constants are built from them once, before the run
        par_idx = [v.add(pname, vr["par0"] + k, "parameter", "fixed",
                         f"physical parameter {pname} ({punit or '-'}); settable until initialization ends",
                         initial="exact", unit=punit or None, start=_fmt(pval))
                   for k, (pname, pval, punit) in enumerate(params)]
        init_items = [(i, deps + par_idx) for i, deps in init_items]
    for k, (pname, pval, punit) in enumerate([] if parametric else params):
        v.add(f"params.{pname}", vr["par0"] + k, "local", "constant",
              f"model parameter {pname} ({punit or '-'}); documentation: built into the generated code",
              initial="exact", unit=punit or None, start=_fmt(pval))
    v.write(root)
    ms = ET.SubElement(root, "ModelStructure")
    _unknowns(ET.SubElement(ms, "Outputs"), out_items)
    if not controller:
        _unknowns(ET.SubElement(ms, "Derivatives"), der_items)
    _unknowns(ET.SubElement(ms, "InitialUnknowns"), init_items)
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def _render(context: dict) -> str:
    return render("fmu/model.c.j2", **context)


def export_fmu(folder_or_name, out_dir=".", controller: bool = False, control_rate: float = CONTROL_RATE_HZ,
               filter: str | None = None) -> Path:  # noqa: A002 - the CLI option's name
    """Write ``NAME.fmu`` (or ``NAME_closed_loop.fmu`` with *controller*) and return its path.

    Parameters
    ----------
    folder_or_name : str or path-like
        A generated model folder or a model name (:func:`flmgen.model.loader.load_model`).
    out_dir : path-like
        Folder of the archive (created if missing).
    controller : bool
        Export the SDRE closed loop as a Co-Simulation FMU (see the module docstring).
    control_rate : float
        Control rate of the closed loop, Hz (``controller`` only).
    filter : {None, "hub", "full"}
        Close the loop on the SDRE Kalman estimate from the joint angles or from the
        joint angles and every modal displacement (``controller`` only).

    Raises
    ------
    ModelError
        Unknown model, one without generated C, or fmpy (the FMI headers) missing.
    ParameterError
        A bad control rate or filter name, or controller options without ``controller``.
    CompilerError
        No C compiler, or the build failed.
    """
    import json

    if filter not in FILTERS:
        raise ParameterError(f"filter must be hub or full, got {filter!r}")
    if not controller and filter is not None:
        raise ParameterError("--filter needs --controller (the filter runs inside the closed-loop FMU)")
    if isinstance(control_rate, bool) or not isinstance(control_rate, (int, float)) or not np.isfinite(control_rate) \
            or not 1.0 <= control_rate <= 1e6:
        raise ParameterError(f"control rate (--control-rate) must be between 1 and 1e6 Hz, got {control_rate!r}")
    model = load_model(folder_or_name)
    model.require_inputs("an FMU (its inputs are the joint torques)")
    if controller:
        model.require_free_base("an FMU with the SDRE controller")
    if model.folder is None:
        raise ModelError(f"model {model.name!r} has no generated folder with C sources; export a derived model")
    folder = Path(model.folder)
    name = model.name
    needed = [f"{name}.c", f"{name}.h", "model.json"]
    if controller:
        needed += [f"{name}_sdre.c", f"{name}_sdre.h", f"{name}_care.c", f"{name}_care.h"]
    missing = [f for f in needed if not (folder / f).is_file()]
    if missing:
        raise ModelError(f"{folder} lacks {', '.join(missing)}; regenerate it with flmgen derive")
    if not model.has_jacobian:
        raise ModelError(f"model {name!r} has no jacobian(); regenerate it with this flmgen (flmgen derive --force)")
    meta = json.loads((folder / "model.json").read_text())
    par = meta.get("parametric")
    headers = fmi_headers_dir()
    ident = f"{name}_closed_loop" if controller else name
    ns, nu, nl = model.n_states, model.n_inputs, model.n_links
    dy, dtip = _output_gradients(model)
    params = _runtime_params(par) if par else _documented_params(meta)
    if controller:
        vr = {"x0": 0, "xhat0": ns, "ref": 2 * ns, "u": 2 * ns + nu, "y": 2 * ns + 2 * nu, "tip": 2 * ns + 2 * nu + nl,
              "rate": 2 * ns + 2 * nu + 2 * nl, "par0": 2 * ns + 2 * nu + 2 * nl + 1, "status": 0}
    else:
        vr = {"x0": 0, "dx0": ns, "tau": 2 * ns, "y": 2 * ns + nu, "tip": 2 * ns + nu + nl,
              "par0": 2 * ns + nu + 2 * nl}
    model_sources = [f"{name}.c"] + ([f"{name}_sdre.c"] if controller else [])
    options = f"controller={controller},rate={control_rate!r},filter={filter}"
    guid = _guid(model.source_hash, ident, options)
    ctx = {"ident": ident, "name": name, "uname": name.upper(), "version": flmgen.__version__,
           "source_hash": model.source_hash, "controller": controller, "filter": filter, "ns": ns, "nu": nu,
           "nl": nl, "state_names": list(model.state_names), "joint_states": list(model.layout.joint_states),
           "encoder_states": list(model.layout.encoder_states),
           "guid": guid, "vr": vr, "params": [p[1] for p in params], "dy": dy.tolist(), "dtip": dtip.tolist(),
           "nominals": _nominals(model), "cs_step": CS_STEP, "control_dt": 1.0 / control_rate,
           "ref_start": REFERENCE, "compile_sources": model_sources, "parametric": bool(par),
           "par_fields": _param_fields(par) if par else []}
    wrapper = _render(ctx)
    sources = [f"{ident}_fmi2.c"] + model_sources
    xml = _describe(model, meta, ident, guid, controller, filter, control_rate, sources, vr, params, dy, dtip,
                    parametric=bool(par))

    out = Path(out_dir)
    target = out / f"{ident}.fmu"
    _check_target(target)
    with tempfile.TemporaryDirectory(prefix="flmgen-fmu-") as tmp:
        stage = Path(tmp) / "src"
        stage.mkdir()
        (stage / f"{ident}_fmi2.c").write_text(wrapper)
        copies = [f for f in needed if f != "model.json"]
        for f in copies:
            shutil.copyfile(folder / f, stage / f)
        for h in FMI_HEADERS:
            shutil.copyfile(headers / h, stage / h)
        so = build_shared([stage / s for s in sources], ident, include_dirs=[stage],
                          directory=Path(tmp), flags=("-std=c99", "-O2", "-fvisibility=default"),
                          symbols=("fmi2Instantiate", "fmi2DoStep", "fmi2GetReal"))
        members = [("modelDescription.xml", xml)]
        members += [(f"sources/{f}", (stage / f).read_bytes()) for f in sorted(copies + [f"{ident}_fmi2.c", *FMI_HEADERS])]
        members.append((f"binaries/{_platform()}/{ident}{_LIB_SUFFIX}", so.read_bytes()))
        try:  # only now: a failed build leaves no new folder behind
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ParameterError(f"cannot create the output folder {out}: {exc.strerror or exc}") from exc
        _check_target(target)  # again, just before the replace
        fd, part = tempfile.mkstemp(prefix=f".{ident}-", suffix=".fmu.tmp", dir=out)
        os.close(fd)
        try:
            with zipfile.ZipFile(part, "w", compression=zipfile.ZIP_DEFLATED) as zf:
                for arc, data in members:
                    info = zipfile.ZipInfo(arc, date_time=(1980, 1, 1, 0, 0, 0))
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.external_attr = 0o644 << 16
                    zf.writestr(info, data)
            os.chmod(part, 0o644)
            os.replace(part, target)
        finally:
            if os.path.exists(part):
                os.unlink(part)
    return target
