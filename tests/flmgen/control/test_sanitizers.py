"""The embedded steps under AddressSanitizer + UndefinedBehaviorSanitizer.

A harness (tests/csrc/step_harness.c) built with ``-fsanitize=address,undefined
-fno-sanitize-recover=all`` together with the model's NAME.c and NAME_sdre.c
reads call records from stdin and checks the contract of NAME_sdre.h on every
call: a known status, only finite outputs, no applied gain (OK, HELD, INITIAL)
for a non-finite input, u = 0 / xhat_dot = 0 on failure statuses; and the contract
of NAME.h for NAME_f / NAME_sdc (a known status, finite outputs, all 0 on a failure),
also at states where the mass matrix is not positive definite. The test
fails on any sanitizer report (the process aborts) or violation. Skipped, with
a message, only where the compiler cannot build with the sanitizers.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import step_harness
from conftest import GENERATED
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

NS = 6
DBL_MAX = sys.float_info.max
SPECIALS = (0.0, 0.1, -1.0, 1e100, 1e200, DBL_MAX, -DBL_MAX, np.nan, np.inf, -np.inf, 5e-324,
            sys.float_info.min / 2, 1e-300)
GAIN = (10.0, 10.0, 100.0, 10.0, 100.0, 10.0)
EPS = (1e-8, 1e-6, 1e-4)
#: the model folder of each harness (set by the fixture)
FOLDERS: dict = {}
MODEL_OK, MODEL_MASS_NOT_PD = 0, 1
STEP_MASS_NOT_PD = 11


VERTICAL = """[beam]
length = 0.9
width = 0.0032
height = 0.019
youngs_modulus = 71e9
density = 2710.0
[hub]
inertia = 5.8598e-4
[payload]
mass = 0.1
[gravity]
g = 9.81
[options]
foreshortening = true
"""


@pytest.fixture(scope="module", params=["flm2", "flm2_hub", "vertical"])
def harness(request, tmp_path_factory, derived):
    name = request.param
    tmp = tmp_path_factory.mktemp("san")
    if name == "vertical":  # a vertical-plane model: the step tracks about the gravity equilibrium
        folder = derived(name, VERTICAL)
    else:
        folder = GENERATED / name
    FOLDERS[name] = folder
    return step_harness.build(folder, name, tmp)


def sdre_rec(op=0, r=2.0, alpha=1.0, woe=1, fallback=0, eps=EPS, q0=(1.0,) * NS, q2=GAIN, x=None, x_ref=None):
    x = np.array([0.3, 0.5, 0.002, 0.01, -0.001, 0.02]) if x is None else x
    x_ref = np.array([1.57, 0, 0, 0, 0, 0]) if x_ref is None else x_ref
    vals = [r, alpha, woe, fallback, *eps, *q0, *q2, *x, *x_ref]
    return " ".join([str(op)] + [step_harness.fmt(v) for v in vals])


def _h(p):
    h = np.zeros((NS, NS))
    for i, j in enumerate([0, 2, 4, 1, 3, 5][: max(0, min(p, NS))]):
        h[i, j] = 1.0
    return h


def _v(p):
    p = max(1, min(p, NS))
    v = np.zeros(NS * NS)
    v[: p * p] = np.diag(np.linspace(0.1, 1.5, p)).ravel()
    return v


def kf_rec(op=3, p=3, alpha=1.0, noi=1, w=0.5, fallback=0, eps=EPS, H=None, V=None, KWKt=None, xhat=None, u=0.2,
           y=None, dt=1e-4):
    H = _h(p).ravel() if H is None else H
    V = _v(p) if V is None else V
    KWKt = 0.5 * np.eye(NS).ravel() if KWKt is None else KWKt
    xhat = np.array([0.3, 0.5, 0.002, 0.01, -0.001, 0.02]) if xhat is None else xhat
    y = np.array([0.3, 0.002, -0.001, 0.5, 0.01, 0.02]) if y is None else y
    vals = [p, alpha, noi, w, fallback, *eps, *H, *V, *KWKt, *xhat, u, *y, dt]
    return " ".join([str(op)] + [step_harness.fmt(v) for v in vals])


def _cases() -> list[str]:
    """Every single-call case of the sweep (normal, extreme, non-finite, denormal, bad config)."""
    out = []
    base_x = np.array([0.3, 0.5, 0.002, 0.01, -0.001, 0.02])
    for v in SPECIALS:
        for i in range(NS):
            x = base_x.copy()
            x[i] = v
            xr = np.array([1.57, 0, 0, 0, 0, 0.0])
            xr[i] = v
            for op in (0, 1):
                for fb in (0, 1, 2):
                    out.append(sdre_rec(op, x=x, fallback=fb))
                out.append(sdre_rec(op, x_ref=xr, woe=0))
                out.append(sdre_rec(op, x_ref=xr, woe=1))
            for op in (2, 3, 4):
                out.append(kf_rec(op, xhat=x))
                out.append(kf_rec(op, xhat=x, noi=0, fallback=1))
                y = np.zeros(NS)
                y[min(i, 2)] = v
                out.append(kf_rec(op, y=y))
        for op in (2, 3, 4):
            out.append(kf_rec(op, u=v))
            out.append(kf_rec(op, dt=v))
        for op in (0, 1):
            out.append(sdre_rec(op, r=v))
            out.append(sdre_rec(op, alpha=v))
            out.append(sdre_rec(op, q0=(v,) * NS, q2=(v,) * NS))
    bad_v = [np.array([[1.0, 2.0], [2.0, 1.0]]), np.array([[1.0, 0.5], [0.4, 1.0]]), np.zeros((2, 2)),
             np.array([[-1.0, 0.0], [0.0, 1.0]]), np.array([[np.nan, 0.0], [0.0, 1.0]])]
    for op in (2, 3, 4):
        for p in (0, -1, 7, 100, -12345):
            out.append(kf_rec(op, p=p))
        for bv in bad_v:
            v = np.zeros(NS * NS)
            v[:4] = bv.ravel()
            out.append(kf_rec(op, p=2, V=v))
        out.append(kf_rec(op, alpha=np.nan))
        out.append(kf_rec(op, w=-1.0))
        out.append(kf_rec(op, noi=0, KWKt=-np.eye(NS).ravel()))
        out.append(kf_rec(op, fallback=9))
        out.append(kf_rec(op, eps=(np.nan, 0, 0)))
    for op in (0, 1):
        for r in (0.0, -1.0, np.nan, np.inf):
            out.append(sdre_rec(op, r=r))
        out.append(sdre_rec(op, q0=(-1.0,) + (1.0,) * (NS - 1)))
        out.append(sdre_rec(op, q0=(0.0,) * NS, q2=(0.0,) * NS))         # valid, no stabilising solution
        out.append(sdre_rec(op, alpha=np.nan))
        out.append(sdre_rec(op, woe=3))
        out.append(sdre_rec(op, fallback=-4))
    return out


def test_sweep_fresh_and_after_a_good_step(harness):
    records = []
    for case in _cases():
        records += ["5", case]                                     # fresh workspaces
        records += ["5", sdre_rec(0), kf_rec(3), kf_rec(3, p=1), case]  # after good steps (p = 1 last)
    out = step_harness.run(harness, records)
    assert out.strip() == f"ok {sum(1 for r in records if r != '5')}"


def _model_rec(op, x, v=0.2):
    return " ".join([str(op)] + [step_harness.fmt(z) for z in (*x, v)])


def test_states_where_the_mass_matrix_is_not_positive_definite(harness, request):
    """At a deflection whose square overflows (every model; M(q) is positive definite at every finite
    moderate state, by construction, which the vertical model with payload and foreshortening checks on
    deflections up to 0.2 m): NAME_f and NAME_sdc return MODEL_MASS_NOT_PD with zero outputs, the steps
    MASS_NOT_PD with u = 0 and finite outputs."""
    from conftest import import_generated

    name = request.node.callspec.params["harness"]
    good = np.array([0.3, 0.5, 0.002, 0.01, -0.001, 0.02])
    bad = [np.array([0.3, 0.5, 1e200, 0.01, -0.001, 0.02])]
    if name == "vertical":
        module = import_generated(FOLDERS[name])
        q = np.array([[0.2, 0.0, d] for d in np.linspace(0.0, 0.2, 201)]).T
        ev = np.linalg.eigvalsh(np.moveaxis(np.asarray(module.mass_matrix(q)), -1, 0))
        assert np.all(ev[:, 0] > 0.0)
    records = [_model_rec(6, good), "8 0", _model_rec(7, good, 1.0), "8 0"]
    for x in bad:
        records += [_model_rec(6, x), f"8 {MODEL_MASS_NOT_PD}", _model_rec(7, x, 1.0), f"8 {MODEL_MASS_NOT_PD}",
                    sdre_rec(0, x=x), f"8 {STEP_MASS_NOT_PD}", "5", sdre_rec(0, x=x), f"8 {STEP_MASS_NOT_PD}"]
        for op in (2, 3):
            records += [kf_rec(op, xhat=x), f"8 {STEP_MASS_NOT_PD}"]
        records += [sdre_rec(0), "8 0"]                                 # a valid state works after it
    out = step_harness.run(harness, records)
    assert out.strip() == f"ok {sum(1 for r in records if r != '5' and not r.startswith('8 '))}"


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
anyfloat = st.one_of(st.sampled_from(SPECIALS), st.floats(width=64), finite.map(lambda v: v * 1e-3))
vec = st.lists(anyfloat, min_size=NS, max_size=NS)


@st.composite
def records(draw):
    out = []
    for _ in range(draw(st.integers(1, 8))):
        kind = draw(st.integers(0, 5))
        fb = draw(st.integers(-1, 3))
        eps = draw(st.lists(st.one_of(st.sampled_from(EPS), anyfloat), min_size=3, max_size=3))
        if kind <= 1:
            good = draw(st.booleans())
            out.append(sdre_rec(kind, r=draw(anyfloat), alpha=draw(st.one_of(st.just(1.0), anyfloat)),
                                woe=draw(st.integers(-1, 2)), fallback=fb, eps=eps,
                                q0=(1.0,) * NS if good else draw(vec), q2=GAIN if good else draw(vec),
                                x=np.array(draw(vec)), x_ref=np.array(draw(vec))))
        elif kind <= 4:
            p = draw(st.integers(-2, 9))
            pp = max(1, min(p, NS))
            rv = np.array(draw(st.lists(anyfloat, min_size=pp * pp, max_size=pp * pp))).reshape(pp, pp)
            with np.errstate(all="ignore"):                         # random SPD-ish V (may overflow)
                spd = (rv @ rv.T).ravel()
            V = _v(p) if draw(st.booleans()) else np.concatenate([spd, np.zeros(NS * NS - pp * pp)])
            out.append(kf_rec(kind, p=p, alpha=draw(st.one_of(st.just(1.0), anyfloat)), noi=draw(st.integers(-1, 2)),
                              w=draw(st.one_of(st.just(0.5), anyfloat)), fallback=fb, eps=eps, V=V,
                              KWKt=np.outer(draw(vec), np.ones(NS)).ravel() if draw(st.booleans()) else None,
                              xhat=np.array(draw(vec)), u=draw(anyfloat), y=np.array(draw(vec)),
                              dt=draw(st.one_of(st.just(1e-4), anyfloat))))
        else:
            out.append("5")
        if draw(st.booleans()):                                    # interleave good steps
            out += [sdre_rec(0), kf_rec(3)]
    return out


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(recs=records())
def test_random_configs_and_inputs(harness, recs):
    out = step_harness.run(harness, recs)
    assert out.startswith("ok ")
