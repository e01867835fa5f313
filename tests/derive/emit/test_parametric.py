"""Parametric models (flmgen derive --parametric): run-time parameters against models derived at them.

The reference is always an ordinary derivation at the same parameters (its own 50-digit modal
integrals), never the parametric module's own numbers.
"""

from __future__ import annotations

import ctypes
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bounds import solve_agreement

from flmgen.derive.api import derive_model
from flmgen.errors import ParameterError
from flmgen.model.cbuild import build_shared
from flmgen.model.numpy_import import import_numpy_module

BASE = {"length": 0.9, "width": 0.0032, "height": 0.019, "youngs_modulus": 71e9, "density": 2710.0,
        "second_moment": 5.253e-11, "hub_inertia": 5.8598e-4}
#: every optional feature at once (payload, modal damping, gravity, foreshortening)
FULL = {**BASE, "payload_mass": 0.1, "payload_inertia": 1e-4, "damping_ratios": [0.01, 0.02], "gravity": 9.81}
KV = {**BASE, "payload_mass": 0.05, "kelvin_voigt": 1.5e-3}


def _toml(p: dict, foreshortening: bool = False) -> str:
    beam = {k: p[k] for k in ("length", "width", "height", "youngs_modulus", "density", "second_moment")}
    out = ["[beam]"] + [f"{k} = {v!r}" for k, v in beam.items()] + ["[hub]", f"inertia = {p['hub_inertia']!r}"]
    if "payload_mass" in p or "payload_inertia" in p:
        out.append("[payload]")
        out += [f"{k} = {p['payload_' + k]!r}" for k in ("mass", "inertia") if "payload_" + k in p]
    if "damping_ratios" in p:
        out += ["[damping]", f"modal_ratios = {list(p['damping_ratios'])!r}"]
    if "kelvin_voigt" in p:
        out += ["[damping]", f"kelvin_voigt = {p['kelvin_voigt']!r}"]
    if "gravity" in p:
        out += ["[gravity]", f"g = {p['gravity']!r}"]
    if foreshortening:
        out += ["[options]", "foreshortening = true"]
    return "\n".join(out) + "\n"


def _derive(tmp_path, p: dict, name: str, parametric: bool = False, foreshortening: bool = False):
    f = tmp_path / f"{name}.toml"
    f.write_text(_toml(p, foreshortening))
    res = derive_model(2, params=f, name=name, out_dir=tmp_path, parametric=parametric)
    return res.folder, import_numpy_module(res.folder, name)


def _random_params(rng, base: dict) -> dict:
    """A random beam within a factor ~2-3 of *base* (every runtime parameter varied)."""
    p = dict(base)
    for k in BASE:
        p[k] = base[k] * float(np.exp(rng.uniform(-0.8, 0.8)))
    p["width"] = min(p["width"], 0.9 * p["height"])
    for k in ("payload_mass", "payload_inertia", "kelvin_voigt", "gravity"):
        if k in base:
            p[k] = base[k] * float(np.exp(rng.uniform(-0.7, 0.7)))
    if "damping_ratios" in base:
        p["damping_ratios"] = [float(z) for z in rng.uniform(0.0, 0.05, 2)]
    return p


def _states(rng, ns: int, k: int = 6) -> np.ndarray:
    scale = np.ones(ns)
    scale[0], scale[1] = np.pi, 3.0
    scale[2::2], scale[3::2] = 0.004, 0.5
    return rng.uniform(-1.0, 1.0, (k, ns)) * scale


def _close(a, b, what, rtol=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    err = np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)
    assert err <= rtol, f"{what}: relative difference {err:.3g}"


def _compare_numpy(pm, ref, params, rng):
    ns = pm.N_STATES
    for x in _states(rng, ns):
        u = float(rng.uniform(-2, 2))
        tol = solve_agreement(ref.mass_matrix(x[::2]))  # f, g, sdc, jacobian solve with M(q); the rest are formulas
        _close(pm.f(x, u, params), ref.f(x, u), "f", rtol=tol)
        _close(pm.g(x, params), ref.g(x), "g", rtol=tol)
        for alpha in (1.0, 0.3):
            for a, b in zip(pm.sdc(x, alpha, params), ref.sdc(x, alpha)):
                _close(a, b, "sdc", rtol=tol)
        _close(pm.mass_matrix(x[::2], params), ref.mass_matrix(x[::2]), "mass_matrix")
        _close(pm.energy(x, params), ref.energy(x), "energy")
        _close(pm.output(x, params), ref.output(x), "output")
        _close(pm.tip_deflection(x, params), ref.tip_deflection(x), "tip_deflection")
        for a, b in zip(pm.jacobian(x, u, params), ref.jacobian(x, u)):
            _close(a, b, "jacobian", rtol=tol)
        _close(pm.tip_position(x, params), ref.tip_position(x), "tip_position")
        length = pm.resolve_params(params)["link1.length"]
        _close(pm.deflection(x, np.linspace(0, length, 7), params=params),
               ref.deflection(x, np.linspace(0, length, 7)), "deflection", rtol=1e-11)
    _close(pm.stiffness(params), ref.stiffness(), "stiffness")
    _close(pm.damping(params) + 1.0, ref.damping() + 1.0, "damping")
    xe, ue = pm.equilibrium(0.4, params)
    xr, ur = ref.equilibrium(0.4)
    _close(xe, xr, "equilibrium x")
    _close(ue + 1.0, ur + 1.0, "equilibrium u")
    x = _states(rng, ns, 1)[0]
    for a, b in zip(pm.sdc_about(x, xe, 1.0, params), ref.sdc_about(x, xr, 1.0)):
        _close(a, b, "sdc_about", rtol=solve_agreement(ref.mass_matrix(x[::2])))


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """Parametric models (plain; every feature with foreshortening; Kelvin-Voigt + payload mass)."""
    tmp = tmp_path_factory.mktemp("param")
    return {"plain": _derive(tmp, BASE, "pplain", parametric=True),
            "full": _derive(tmp, FULL, "pfull", parametric=True, foreshortening=True),
            "kv": _derive(tmp, KV, "pkv", parametric=True)}


@pytest.mark.numerics
@pytest.mark.parametrize("which, base, fore, seeds", [("plain", BASE, False, (1, 2)), ("full", FULL, True, (3, 4)),
                                                       ("kv", KV, False, (5,))])
def test_numpy_matches_a_model_derived_at_the_same_parameters(models, tmp_path, which, base, fore, seeds):
    _, pm = models[which]
    for seed in seeds:
        rng = np.random.default_rng(seed)
        p = _random_params(rng, base)
        _, ref = _derive(tmp_path, p, f"ref{which}{seed}", foreshortening=fore)
        _compare_numpy(pm, ref, p, rng)
        # the defaults are the derivation's parameters
    _, ref0 = _derive(tmp_path, base, f"ref{which}0", foreshortening=fore)
    _compare_numpy(pm, ref0, {}, np.random.default_rng(0))
    x = _states(np.random.default_rng(9), pm.N_STATES, 1)[0]
    np.testing.assert_array_equal(pm.f(x, 0.3), pm.f(x, 0.3, {}))


def test_params_validation(models):
    _, pm = models["full"]
    x = np.zeros(pm.N_STATES)
    bad = [({"lenght": 1.0}, "lenght"), ({"length": -1.0}, "length"), ({"density": float("nan")}, "density"),
           ({"youngs_modulus": "71e9"}, "youngs_modulus"), ({"payload_mass": -0.1}, "payload_mass"),
           ({"damping_ratios": [0.01]}, "damping_ratios"), ({"gravity": 0.0}, "gravity"),
           ({"hub_inertia": 1e300}, "hub_inertia"), ({"width": True}, "width")]
    for params, key in bad:
        with pytest.raises(ParameterError, match=key):
            pm.f(x, 0.0, params)
    with pytest.raises(ParameterError, match="hub_inertia"):
        pm.resolve_params({"hub_inertia": 1e12})  # eta above 1e12
    with pytest.raises(ParameterError, match="dict"):
        pm.f(x, 0.0, [("length", 1.0)])
    assert issubclass(ParameterError, ValueError)
    # zero payload is allowed (>= 0), second_moment None is height * width^3 / 12
    p = pm.resolve_params({"payload_mass": 0.0, "second_moment": None})
    assert p["link1.second_moment"] == pytest.approx(BASE["height"] * BASE["width"] ** 3 / 12, rel=1e-15)


def test_constants_cache_follows_the_dict(models):
    _, pm = models["plain"]
    p = {"length": 1.2}
    c1 = pm.constants(p)
    assert pm._consts(p) is pm._consts(p)  # the last dict's constants are reused
    p["length"] = 0.7  # a changed dict is not a cache hit
    assert pm.constants(p)["L1"] == 0.7 and c1["L1"] == 1.2


def test_hub_exact_parametric_is_refused_by_the_cli(tmp_path):
    exe = Path(sys.executable).parent / "flmgen"
    cmd = [str(exe), "derive", "--modes", "2", "--parametric", "--shapes", "hub-exact", "--out", str(tmp_path)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("error:") and "hub-exact" in r.stderr and "eta" in r.stderr
    assert "Traceback" not in r.stderr
    assert not any(tmp_path.iterdir())
    with pytest.raises(ParameterError, match="clamped-free"):
        derive_model(2, family="hub-exact", out_dir=tmp_path, parametric=True)


# --- C ------------------------------------------------------------------------------------------
_DP = ctypes.POINTER(ctypes.c_double)


class _CParam:
    """ctypes access to a parametric model's C (NAME_params / NAME_consts are structs of doubles)."""

    def __init__(self, folder, module):
        import json

        desc = json.loads((folder / "model.json").read_text())
        self.name = name = desc["name"]
        self.par = desc["parametric"]
        self.ns, self.nq = module.N_STATES, module.N_COORDS
        self.canonical = module.canonical_params  # the single-link spellings (length, payload_mass) read too
        path = build_shared([folder / f"{name}.c"], f"{name}_ptest", flags=("-std=c99", "-O2"),
                            symbols=(f"{name}_f", f"{name}_consts_init"))
        self.lib = ctypes.CDLL(str(path))
        self.n_consts = len(self.par["formulas"])

    def params(self, values: dict) -> np.ndarray:
        out = []
        values = self.canonical(values)
        for p in self.par["params"]:
            v = values.get(p["name"], p["default"])
            out += list(v) if p["kind"] == "ratios" else [v]
        return np.array(out, dtype=float)

    def consts(self, values: dict) -> tuple[int, np.ndarray]:
        c = np.zeros(self.n_consts)
        fn = getattr(self.lib, f"{self.name}_consts_init")
        fn.restype = ctypes.c_int
        status = fn(self.params(values).ctypes.data_as(_DP), c.ctypes.data_as(_DP))
        return status, c

    def call(self, what: str, c: np.ndarray, *args, restype=None):
        fn = getattr(self.lib, f"{self.name}_{what}")
        fn.restype = restype
        conv = [a.ctypes.data_as(_DP) if isinstance(a, np.ndarray) else ctypes.c_double(a) for a in args]
        return fn(c.ctypes.data_as(_DP), *conv)


def _compare_c(cm: _CParam, ref, params, rng):
    status, c = cm.consts(params)
    assert status == 0
    ns, nq = cm.ns, cm.nq
    for x in _states(rng, ns, 4):
        u = float(rng.uniform(-2, 2))
        tol = solve_agreement(ref.mass_matrix(x[::2]))  # the C Cholesky against the reference's LAPACK solve
        xd = np.zeros(ns)
        ua = np.array([u])
        cm.call("f", c, x, ua, xd)
        _close(xd, ref.f(x, u), "C f", rtol=tol)
        A, B = np.zeros(ns * ns), np.zeros(ns)
        cm.call("sdc", c, x, 0.3, A, B)
        ra, rb = ref.sdc(x, 0.3)
        _close(A.reshape(ns, ns), ra, "C sdc A", rtol=tol)
        _close(B, rb[:, 0], "C sdc B", rtol=tol)
        cm.call("jacobian", c, x, ua, A, B)
        ja, jb = ref.jacobian(x, u)
        _close(A.reshape(ns, ns), ja, "C jacobian", rtol=tol)
        M = np.zeros(nq * nq)
        cm.call("mass_matrix", c, np.ascontiguousarray(x[::2]), M)
        _close(M.reshape(nq, nq), ref.mass_matrix(x[::2]), "C mass_matrix")
        _close(cm.call("energy", c, x, restype=ctypes.c_double), ref.energy(x), "C energy")
        for what in ("output", "tip_deflection"):
            out = np.zeros(1)
            cm.call(what, c, x, out)
            _close(out, getattr(ref, what)(x), f"C {what}")


@pytest.mark.numerics
@pytest.mark.parametrize("which, base, fore, seed", [("plain", BASE, False, 11), ("full", FULL, True, 12)])
def test_c_matches_a_model_derived_at_the_same_parameters(models, tmp_path, which, base, fore, seed):
    folder, pm = models[which]
    cm = _CParam(folder, pm)
    rng = np.random.default_rng(seed)
    p = _random_params(rng, base)
    _, ref = _derive(tmp_path, p, f"cref{which}{seed}", foreshortening=fore)
    _compare_c(cm, ref, p, rng)
    # the C constants are the NumPy module's
    _, c = cm.consts(p)
    np.testing.assert_allclose(c, list(pm.constants(p).values()), rtol=1e-15, atol=0)


def test_c_params_check_statuses(models):
    folder, pm = models["full"]
    cm = _CParam(folder, pm)
    fn = getattr(cm.lib, f"{cm.name}_params_status_name")
    fn.restype = ctypes.c_char_p
    up = cm.name
    cases = {"NONFINITE": {"density": float("inf")}, "NOT_POSITIVE": {"length": 0.0},
             "MAGNITUDE": {"payload_mass": 1e-70}, "ETA": {"hub_inertia": 1e12},
             "DERIVED_MAGNITUDE": {"youngs_modulus": 1e40, "second_moment": 1e40}}
    seen = set()
    for label, change in cases.items():
        status, c = cm.consts(change)
        assert fn(status).decode() == label, (up, change, status)
        assert not np.any(c), "constants written although the parameters are invalid"
        seen.add(status)
    assert len(seen) == len(cases) and cm.consts({})[0] == 0
    chk = getattr(cm.lib, f"{cm.name}_params_check")
    chk.restype = ctypes.c_int
    assert fn(chk(None)).decode() == "NULL"
    # negative damping ratio
    assert fn(cm.consts({"damping_ratios": [0.01, -0.1]})[0]).decode() == "NOT_POSITIVE"


def test_c_backend_and_fmu_of_a_parametric_model(models, tmp_path):
    from flmgen.export.fmu import export_fmu
    from flmgen.model.loader import load_model

    folder, pm = models["full"]
    cm, nm = load_model(folder, backend="c"), load_model(folder)
    rng = np.random.default_rng(21)
    for x in _states(rng, pm.N_STATES, 3):  # the C backend runs a parametric model at its defaults
        _close(cm.f(x, 0.4), pm.f(x, 0.4), "C backend f")
        _close(cm.sdc(x, 0.5)[0], nm.sdc(x, 0.5)[0], "C backend sdc")
        _close(cm.jacobian(x, 0.4)[0], pm.jacobian(x, 0.4)[0], "C backend jacobian")
        _close(cm.energy(x), pm.energy(x), "C backend energy")
    _close(cm.equilibrium(0.3)[0], pm.equilibrium(0.3)[0], "C backend equilibrium")
    # its FMU has the parameters as FMI parameters (tests/flmgen/export/test_fmu_parametric.py runs them)
    validation = pytest.importorskip("fmpy.validation", reason="fmpy is not installed")
    assert validation.validate_fmu(str(export_fmu(folder, out_dir=tmp_path))) == []


def test_regeneration_from_model_json_is_byte_identical(models, tmp_path):
    from click.testing import CliRunner

    from flmgen.cli.main import main
    from flmgen.derive.regen import read_inputs

    folder, _ = models["plain"]
    assert read_inputs(folder / "model.json")["parametric"] is True
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    res = CliRunner().invoke(main, ["derive", "--from", str(folder / "model.json"), "--out", str(tmp_path), "-q"])
    assert res.exit_code == 0, res.output
    after = {p.name: p.read_bytes() for p in (tmp_path / folder.name).iterdir() if p.is_file()}
    assert after == before
    # a fixed model at the same parameters has another input hash (never reused for the parametric one)
    import json

    desc = json.loads(before["model.json"])
    assert "parametric" in desc and desc["parametric"]["structural_zeros"] == ["K_1_1_2", "M_1_1_2"]


_HARNESS = r"""
#include <math.h>
#include <stdio.h>
#include "P.h"
#include "P_sdre.h"
int main(void)
{
    P_sdre_workspace ws;
    P_kf_workspace kws;
    P_sdre_config c = P_sdre_config_paper();
    P_kf_config k;
    double x[6] = {0.1, 0, 1e-3, 0, 0, 0}, xr[6] = {1.0, 0, 0, 0, 0, 0}, u = 1, y[3] = {0.1, 1e-3, 0}, xn[6];
    int s, i;
    P_kf_config_paper(1, &k);
    P_sdre_init(&ws);
    P_kf_init(&kws);
    for (i = 0; i < 40; ++i) { /* the parameters change every call: constants and equilibrium rebuilt */
        c.params.link1_length = 0.8 + 0.005 * i;
        c.params.gravity = 9.0 + 0.02 * i;
        k.params = c.params;
        s = P_sdre_control(&c, x, xr, &ws, &u);
        if (s != 0 || !isfinite(u)) return 10 + s;
        s = P_kf_step(&k, x, &u, y, 1e-4, &kws, xn);
        if (s != 0) return 30 + s;
    }
    c.params.link1_length = NAN;
    if (P_sdre_control(&c, x, xr, &ws, &u) != 6 || u != 0.0) return 2;
    c.params.link1_length = 0.9;
    c.params.link1_damping_ratios[1] = -1.0;
    if (P_sdre_control_held(&c, x, xr, &ws, &u) != 6 || u != 0.0) return 3;
    k.params.gravity = 0.0;
    if (P_kf_step(&k, x, &u, y, 1e-4, &kws, xn) != 6 || xn[2] != x[2]) return 4;
    c.params.link1_damping_ratios[1] = 0.01;
    c.params.link1_hub_inertia = 1e300;
    if (P_sdre_control(&c, x, xr, &ws, &u) != 6) return 5;
    c.params.link1_hub_inertia = 5.8598e-4;
    if (P_sdre_control(&c, x, xr, &ws, &u) != 0) return 6;
    puts("ok");
    return 0;
}
"""


def test_parametric_step_under_sanitizers(models, tmp_path):
    """Parameters changing on every call, and invalid ones, under ASan + UBSan (statuses checked in C)."""
    import re
    import shutil

    folder, _ = models["full"]
    name = folder.name
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    src = tmp_path / "h.c"
    src.write_text(re.sub(r"\bP(?=[_.])", name, _HARNESS))
    exe = tmp_path / "h"
    cmd = [cc, "-std=c99", "-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-Wall",
           "-Wextra", "-Wshadow", "-Werror", "-pedantic", f"-I{folder}", str(src), str(folder / f"{name}.c"),
           str(folder / f"{name}_sdre.c"), "-lm", "-o", str(exe)]
    build = subprocess.run(cmd, capture_output=True, text=True)
    if build.returncode != 0 and "sanitize" in build.stderr:
        pytest.skip(f"the compiler cannot build with sanitizers: {build.stderr[:200]}")
    assert build.returncode == 0, build.stderr
    r = subprocess.run([str(exe)], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", (r.returncode, r.stdout, r.stderr[-2000:])


def test_parametric_from_a_fixed_models_description_gets_its_own_folder(tmp_path):
    from click.testing import CliRunner

    from flmgen.cli.main import main

    fixed = derive_model(1, out_dir=tmp_path).folder
    before = (fixed / "flm1.py").read_bytes()
    res = CliRunner().invoke(main, ["derive", "--from", str(fixed / "model.json"), "--parametric", "-q"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "flm1p" / "flm1p.py").is_file() and (fixed / "flm1.py").read_bytes() == before
    pm = import_numpy_module(tmp_path / "flm1p", "flm1p")
    x = np.array([0.0, 0.1, 1e-3, 0.0])
    ref = import_numpy_module(fixed, "flm1")
    _close(pm.f(x, 0.2), ref.f(x, 0.2), "f at the defaults")
