"""One arm, one pipeline: a [beam] file and the same arm as one [[link]] give the same model, and every
model, a single link included, has the embedded SDRE step (u[NU], cfg->r[NU]).

* The [beam] form and the [[link]] form of one arm with payload, modal damping, gravity and
  foreshortening: the same description (byte-identical apart from ``name`` and the hashes), the same
  f and M(q), and both embedded steps compile and take one step at rest (status OK, finite u).
* The paper's Section 6 scenario (a pi/2 step, the paper's weights and full-state filter, 10 kHz,
  plant by RK4 with the torque held) run by a small C driver on the embedded step of the Table 1
  model in both forms and on the step committed before the pipelines became one (commit
  :data:`BEFORE`, single-link signatures with a scalar u): the same trajectory.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess

import numpy as np
import pytest
from arms import TABLE1_BEAM, TABLE1_LINK
from bounds import solve_agreement
from conftest import C_WARNINGS, GENERATED, ROOT, import_generated
from derive_cache import derived_text

from flmgen.derive.api import derive_model

BEFORE = "a3d1842"
BEAM = TABLE1_BEAM
LINK = TABLE1_LINK
OPTIONS = "[payload]\nmass = 0.1\ninertia = 1e-4\n[gravity]\ng = 9.81\n[options]\nforeshortening = true\n"
#: (the [beam] file, the [[link]] file) of one arm with payload, modal damping, gravity and foreshortening
EVERYTHING = (BEAM + "[damping]\nmodal_ratios = [0.01, 0.02]\n" + OPTIONS,
              LINK + "modal_ratios = [0.01, 0.02]\n" + OPTIONS)


def _cc() -> str:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    return cc


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """The arm with every option derived from its [beam] and its [[link]] file: (beam folder, link folder)."""
    return tuple(derived_text(text, name, 2) for name, text in zip(("beamform", "linkform"), EVERYTHING))


def test_both_forms_give_the_same_description(both):
    beam, link = (json.loads((f / "model.json").read_text()) for f in both)
    assert beam["name"] == "beamform" and link["name"] == "linkform"
    assert beam["content_hash"] != link["content_hash"]  # the name is part of the content
    for d in (beam, link):
        for key in ("name", "input_hash", "content_hash"):
            d.pop(key)
    assert json.dumps(beam, sort_keys=True, indent=1) == json.dumps(link, sort_keys=True, indent=1)
    assert beam["features"] == {"damping": ["modal"], "foreshortening": True, "gravity": True, "joint_mass": [],
                                "modes": [2], "payload_inertia": True, "payload_mass": True}


@pytest.mark.numerics
def test_both_forms_give_the_same_f_and_mass_matrix(both):
    beam, link = (import_generated(f) for f in both)
    assert beam.STATE_NAMES == link.STATE_NAMES == ("theta", "theta_dot", "delta1", "delta1_dot", "delta2",
                                                    "delta2_dot")
    rng = np.random.default_rng(23)
    for _ in range(20):
        x = rng.normal(size=6) * np.array([2.0, 3.0, 0.005, 0.2, 0.002, 0.2])
        u = rng.normal(size=1)
        M = beam.mass_matrix(x[::2])
        np.testing.assert_allclose(link.mass_matrix(x[::2]), M, rtol=1e-12, atol=0)
        f = beam.f(x, u)
        tol = 1e-12 + solve_agreement(M)
        np.testing.assert_allclose(link.f(x, u), f, rtol=0, atol=tol * np.abs(f).max())


_AT_REST = r"""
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
    double x[P_SDRE_NS] = {0.0}, x_ref[P_SDRE_NS] = {0.0}, u[P_SDRE_NU], y[P_SDRE_NS] = {0.0}, xn[P_SDRE_NS];
    int s, j;
    P_kf_config_paper(1, &k);
    P_sdre_init(&ws);
    P_kf_init(&kws);
    s = P_sdre_control(&c, x, x_ref, &ws, u);
    for (j = 0; j < P_SDRE_NU; ++j)
        if (!isfinite(u[j])) return 20;
    if (s != P_UP_STEP_OK) return 10 + s;
    s = P_kf_step(&k, x, u, y, 1e-4, &kws, xn);
    if (s != P_UP_STEP_OK) return 30 + s;
    printf("%.17g\n", u[0]);
    return 0;
}
"""


def _program(folder, template: str, tmp_path, extra=()) -> str:
    """Compile *template* (``P`` the model's name, ``P_UP`` its upper case) against the model in *folder*."""
    name = folder.name
    src = tmp_path / f"{name}_driver.c"
    text = re.sub(r"\bP_UP_", name.upper() + "_", template)
    src.write_text(re.sub(r"\bP(?=[_.])", name, text))
    exe = tmp_path / f"{name}_driver"
    cmd = [_cc(), "-std=c99", "-O2", *C_WARNINGS, *extra, f"-I{folder}", str(src), str(folder / f"{name}.c"),
           str(folder / f"{name}_sdre.c"), "-lm", "-o", str(exe)]
    build = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr
    return str(exe)


def test_both_forms_have_an_embedded_step_that_runs_at_rest(both, tmp_path):
    outputs = []
    for folder in both:
        r = subprocess.run([_program(folder, _AT_REST, tmp_path)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, (folder.name, r.returncode, r.stderr)
        outputs.append(float(r.stdout))
    assert outputs[0] == outputs[1] and abs(outputs[0]) < 1e-12  # hanging at rest: no torque


#: the paper's scenario on the embedded step: x(0) = 0, a pi/2 step of the hub angle, the paper's weights
#: and full-state filter (noise free), 10 kHz, plant by classical RK4 with u held; prints t, theta, u
#: every 5 ms. OLD_API: the single-link signatures of before (NAME_f and the filter steps take a double u,
#: NAME_kf_config_paper returns the config).
_SCENARIO = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "P.h"
#include "P_sdre.h"
#define NS P_SDRE_NS
#ifdef OLD_API
#define NU 1
#define U_ARG(u) ((u)[0])
#else
#define NU P_SDRE_NU
#define U_ARG(u) (u)
#endif
static int rk4(const double *x, const double *u, double h, double *out)
{
    double k1[NS], k2[NS], k3[NS], k4[NS], t[NS];
    int i, s = P_f(x, U_ARG(u), k1);
    for (i = 0; i < NS; ++i) t[i] = x[i] + 0.5 * h * k1[i];
    s |= P_f(t, U_ARG(u), k2);
    for (i = 0; i < NS; ++i) t[i] = x[i] + 0.5 * h * k2[i];
    s |= P_f(t, U_ARG(u), k3);
    for (i = 0; i < NS; ++i) t[i] = x[i] + h * k3[i];
    s |= P_f(t, U_ARG(u), k4);
    for (i = 0; i < NS; ++i) out[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    return s;
}
int main(int argc, char **argv)
{
    P_sdre_workspace ws;
    P_kf_workspace kws;
    P_sdre_config c = P_sdre_config_paper();
    P_kf_config k;
    double x[NS] = {0.0}, xhat[NS] = {0.0}, x_ref[NS] = {0.0}, u[NU], y[NS], xn[NS], xhn[NS];
    const double dt = 1e-4;
    long i, steps = (long)(atof(argc > 1 ? argv[1] : "1") / dt + 0.5);
    int s, j, m;
    x_ref[0] = 1.5707963267948966;
#ifdef OLD_API
    k = P_kf_config_paper(1);
#else
    P_kf_config_paper(1, &k);
#endif
    P_sdre_init(&ws);
    P_kf_init(&kws);
    for (i = 0; i < steps; ++i) {
        s = P_sdre_control(&c, xhat, x_ref, &ws, u);
        if (s != P_UP_STEP_OK && s != P_UP_STEP_HELD) return 10 + s;
        for (j = 0; j < k.p; ++j) {
            y[j] = 0.0;
            for (m = 0; m < NS; ++m) y[j] += k.H[j * NS + m] * x[m];
        }
        if (rk4(x, u, dt, xn) != 0) return 2;
        s = P_kf_step(&k, xhat, U_ARG(u), y, dt, &kws, xhn);
        if (s != P_UP_STEP_OK && s != P_UP_STEP_HELD) return 30 + s;
        for (m = 0; m < NS; ++m) {
            x[m] = xn[m];
            xhat[m] = xhn[m];
        }
        if ((i + 1) % 50 == 0) printf("%.17g %.17g %.17g\n", (i + 1) * dt, x[0], u[0]);
    }
    return 0;
}
"""
DURATION = 5.0


def _run_scenario(folder, tmp_path, extra=()) -> np.ndarray:
    r = subprocess.run([_program(folder, _SCENARIO, tmp_path, extra), str(DURATION)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, (folder.name, r.returncode, r.stderr)
    return np.loadtxt(r.stdout.splitlines())


@pytest.fixture(scope="module")
def before(tmp_path_factory):
    """The committed flm2 folder of commit BEFORE (NAME.[ch], NAME_sdre.[ch], NAME_care.[ch])."""
    folder = tmp_path_factory.mktemp("before") / "flm2"
    folder.mkdir()
    for f in ("flm2.c", "flm2.h", "flm2_sdre.c", "flm2_sdre.h", "flm2_care.c", "flm2_care.h"):
        r = subprocess.run(["git", "show", f"{BEFORE}:generated/flm2/{f}"], cwd=ROOT, capture_output=True, text=True,
                           timeout=60)
        if r.returncode != 0:
            pytest.skip(f"this checkout lacks commit {BEFORE}: {r.stderr.strip()[:200]}")
        (folder / f).write_text(r.stdout)
    return folder


def test_the_paper_scenario_on_the_embedded_step_of_one_link_in_both_forms(before, tmp_path):
    link_form = tmp_path / "one.toml"
    link_form.write_text(LINK)
    chain_of_one = derive_model(2, params=link_form, name="one2", out_dir=tmp_path).folder
    ours = _run_scenario(GENERATED / "flm2", tmp_path)
    theirs = _run_scenario(before, tmp_path, ("-DOLD_API",))
    one = _run_scenario(chain_of_one, tmp_path)
    assert ours.shape == (int(DURATION / 5e-3), 3)
    # the same arm in the other file form: the same code but for the names, the same numbers
    np.testing.assert_array_equal(one, ours)
    # against the step of before: the models differ by the rounding of M(q) and r (the order of their sums),
    # which the CARE solutions and the stable loop carry along; far below the scenario's resolution
    np.testing.assert_allclose(ours[:, 1], theirs[:, 1], rtol=0, atol=1e-9 * math.pi / 2)
    np.testing.assert_allclose(ours[:, 2], theirs[:, 2], rtol=0, atol=1e-9 * np.abs(theirs[:, 2]).max())
    # the hub reaches the reference and stays within 2 % of the step
    late = ours[ours[:, 0] >= 4.5, 1]
    assert np.all(np.abs(late - math.pi / 2) < 0.02 * math.pi / 2)
