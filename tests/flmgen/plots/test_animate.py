"""``flmgen animate`` and ``flmgen modes`` (flmgen/plots/: animate, results, results_model, clip, scene, mode_plot;
flmgen/cli/animate.py).

The results folders here are written by the tests (a made-up trajectory in the
``flmgen simulate`` format), so nothing depends on a simulation run.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from flmgen.cli.main import main
from flmgen.model.loader import load_model
from flmgen.plots.clip import frame_times, make_clip
from flmgen.plots.mode_plot import linearised_modes, mode_deflection
from flmgen.plots.results import load_results
from flmgen.plots.results_model import results_model
from flmgen.plots.scene import Scene

T_END, DT = 1.0, 0.01
REF = 1.57


def trajectory(t):
    """A smooth made-up run: theta ramps to REF, the modes ring (m), as CSV columns."""
    theta = REF * (1 - np.cos(np.pi * t)) / 2
    d1 = 0.004 * np.sin(2 * np.pi * 3 * t) * np.exp(-t)
    d2 = 2e-4 * np.cos(2 * np.pi * 11 * t)
    cols = [theta, np.gradient(theta, t), d1, np.gradient(d1, t), d2, np.gradient(d2, t)]
    return np.column_stack([t, np.sin(5 * t)] + cols)


def recorded(model) -> dict:
    """The folder and description hash flmgen simulate records for *model* (read here from model.json)."""
    folder = os.path.abspath(model.folder)
    return {"path": folder, "description_hash": json.loads(Path(folder, "model.json").read_text())["content_hash"]}


def write_results(folder, model_name="flm2", source_hash=None, cases=("sdre", "kf-hub"), header=None):
    """A results folder as ``flmgen simulate`` writes it; with *source_hash* given, as an older flmgen wrote
    it (the model by name only, no folder or description hash)."""
    folder.mkdir(parents=True, exist_ok=True)
    model = load_model(model_name) if source_hash is None else None
    t = np.arange(0.0, T_END + DT / 2, DT)
    data = trajectory(t)
    names = ["theta", "theta_dot", "delta1", "delta1_dot", "delta2", "delta2_dot"]
    for case in cases:
        if case == "sdre":
            head, rows = ["t", "u"] + names, data
        else:  # a filter case: the estimate columns follow
            head, rows = ["t", "u"] + names + [f"{n}_hat" for n in names], np.hstack([data, 0.9 * data[:, 2:]])
        if header is not None:
            head, rows = header, rows[:, : len(header)]
        np.savetxt(folder / f"{case}.csv", rows, delimiter=",", header=",".join(head), comments="", fmt="%.17g")
    metrics = {
        "model": {"name": model_name, **(recorded(model) if model is not None else {}), "n_modes": 2,
                  "source_hash": source_hash if source_hash is not None else model.source_hash, "backend": "c"},
        "scenario": {"reference": REF, "duration": T_END},
        "cases": {},
    }
    (folder / "metrics.json").write_text(json.dumps(metrics))
    return folder


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return write_results(tmp_path_factory.mktemp("run") / "res")


def invoke(*args, env=None):
    return CliRunner().invoke(main, list(args), env=env)


# --- frames and timing --------------------------------------------------------


@pytest.mark.parametrize("fps, speed, n", [(10, 0.5, 21), (25, 2.0, 13), (20, 1.0, 21), (4, 3.0, 2)])
def test_frame_times_follow_fps_and_speed(fps, speed, n):
    times = frame_times(0.0, T_END, fps, speed)
    assert len(times) == n
    np.testing.assert_allclose(times, np.arange(n) * speed / fps, rtol=0, atol=1e-15)
    assert times[-1] <= T_END + 1e-12 and times[-1] + speed / fps > T_END + 1e-12


def test_drawn_beam_equals_the_models_deflection_at_that_frame(run_dir):
    results = load_results(run_dir, "sdre")
    model, notes = results_model(results)
    assert notes == []
    k_fac = 7.0
    clip = make_clip(results, model, fps=10, speed=0.5, start=0.1, duration=0.5, exaggerate=k_fac, n_points=33)
    scene = Scene(model, clip, results, n_points=33, dpi=40)
    t = np.arange(0.0, T_END + DT / 2, DT)
    data = trajectory(t)
    s = np.linspace(0.0, model.layout.link_lengths[0], 33)
    for k in (0, 3, len(clip.times) - 1):
        scene.frame(k)
        tk = 0.1 + k * 0.5 / 10
        x_k = np.array([np.interp(tk, t, data[:, 2 + j]) for j in range(6)])  # the state at that frame
        xy = scene.links[0].get_xydata()
        c, sn = np.cos(x_k[0]), np.sin(x_k[0])
        local_x = c * xy[:, 0] + sn * xy[:, 1]
        local_y = -sn * xy[:, 0] + c * xy[:, 1]
        np.testing.assert_allclose(local_x, s, rtol=0, atol=1e-12)
        np.testing.assert_allclose(local_y / k_fac, model.module.deflection(x_k, s, 1), rtol=0, atol=1e-12)
        trace = scene.trace.get_xydata()  # the CSV rows in [start, t_k), then the tip now
        np.testing.assert_allclose(trace[-1], xy[-1], atol=1e-15)
        assert len(trace) == np.count_nonzero((t >= 0.1 - 1e-9) & (t < tk - 1e-9)) + 1
        i = int(np.argmin(np.abs(t - 0.1)))  # the first row of the trace: the tip at that CSV row
        tip0 = (s[-1] + 1j * k_fac * model.tip_deflection(data[i, 2:])[0]) * np.exp(1j * data[i, 2])
        np.testing.assert_allclose(trace[0], [tip0.real, tip0.imag], atol=1e-12)
        assert scene.stamp.get_text() == f"t = {tk:6.3f} s"
    scene.close()


def test_default_exaggeration_is_round_and_makes_the_motion_visible(run_dir):
    results = load_results(run_dir, "sdre")
    model, _ = results_model(results)
    clip = make_clip(results, model, fps=10, speed=1.0)
    k_fac = clip.exaggerate
    assert make_clip(results, model, fps=7, speed=0.3).exaggerate == k_fac  # not a matter of frame sampling
    mant = k_fac / 10 ** np.floor(np.log10(k_fac))
    assert np.isclose(mant, 1) or np.isclose(mant, 2) or np.isclose(mant, 5)
    s = np.linspace(0.0, model.layout.link_lengths[0], 61)
    rows = trajectory(np.arange(0.0, T_END + DT / 2, DT))[:, 2:]  # every CSV row of the window
    d = np.array([np.max(np.abs(model.module.deflection(x, s))) for x in np.vstack((rows, clip.states))])
    reach = np.max(np.hypot(s, d.max()))
    drawn_med, drawn_max = k_fac * np.median(d), k_fac * d.max()
    assert drawn_med <= 0.1 * reach + 1e-12 and drawn_max <= 0.3 * reach + 1e-12
    # the next round factor up (x2 or x2.5) would break one of the two bounds, so k_fac is not needlessly small
    nxt = k_fac * (2.5 if np.isclose(mant, 2) else 2.0)
    assert nxt * np.median(d) > 0.1 * reach or nxt * d.max() > 0.3 * reach
    assert k_fac >= 10  # at true scale a 4 mm ringing on a 0.9 m beam would not show


def test_cli_writes_a_gif_with_the_requested_frames_and_timing(run_dir, tmp_path):
    out = tmp_path / "arm.gif"
    res = invoke("animate", str(run_dir), "--fps", "10", "--speed", "0.5", "--duration", "0.3", "--out", str(out),
                 "--dpi", "40", "--exaggerate", "20")
    assert res.exit_code == 0, res.output
    assert "7 frames" in res.output and "deflection x 20" in res.output
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 7
        assert im.info["duration"] == 100  # ms per frame = 1000 / fps
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        im.seek(6)
        last = np.asarray(im.convert("RGB"))
    assert first.shape == (180, 288, 3) and np.any(first != last)  # 7.2 x 4.5 in at 40 dpi; the arm moved
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary file left behind


def test_filter_case_and_default_output_name(tmp_path):
    run = write_results(tmp_path / "res")
    res = invoke("animate", str(run), "--case", "kf-hub", "--fps", "5", "--duration", "0.2", "--dpi", "30")
    assert res.exit_code == 0, res.output
    with Image.open(run / "animation-kf-hub.gif") as im:
        assert im.n_frames == 2


def test_hash_mismatch_is_refused_and_override_is_used(tmp_path):
    run = write_results(tmp_path / "res", source_hash="0" * 64)
    res = invoke("animate", str(run), "--fps", "5", "--duration", "0.2", "--dpi", "30", "--out", str(tmp_path / "a.gif"))
    assert res.exit_code == 2 and "is not the one that produced" in res.output and "0" * 64 in res.output
    assert not (tmp_path / "a.gif").exists()
    res = invoke("animate", str(run), "--model", "flm2_hub", "--fps", "5", "--duration", "0.2", "--dpi", "30",
                 "--out", str(tmp_path / "b.gif"))
    assert res.exit_code == 0 and "flm2_hub" in res.output and "warning:" in res.output


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="no ffmpeg binary on the PATH")
def test_cli_writes_an_mp4_with_ffmpeg(run_dir, tmp_path):
    out = tmp_path / "arm.mp4"
    res = invoke("animate", str(run_dir), "--fps", "10", "--duration", "0.3", "--out", str(out), "--dpi", "40")
    assert res.exit_code == 0, res.output
    assert out.stat().st_size > 0 and out.read_bytes()[4:8] == b"ftyp"  # an MP4 (ISO base media) file


# --- errors: exit 2 with a clear message --------------------------------------


def test_missing_folder_is_exit_2(tmp_path):
    res = invoke("animate", str(tmp_path / "nowhere"))
    assert res.exit_code == 2 and "error: results folder" in res.output and "does not exist" in res.output


def test_folder_without_metrics_is_exit_2(tmp_path):
    (tmp_path / "sdre.csv").write_text("t,u\n")
    res = invoke("animate", str(tmp_path))
    assert res.exit_code == 2 and "no metrics.json" in res.output


def test_missing_case_is_exit_2_and_lists_the_cases(run_dir):
    res = invoke("animate", str(run_dir), "--case", "kf-full")
    assert res.exit_code == 2 and "no kf-full.csv" in res.output and "available: kf-hub, sdre" in res.output


def test_unknown_case_is_exit_2(run_dir):
    res = invoke("animate", str(run_dir), "--case", "everything")
    assert res.exit_code == 2 and "Invalid value for '--case'" in res.output


def test_paper_model_is_exit_2(run_dir, tmp_path):
    res = invoke("animate", str(run_dir), "--model", "paper", "--out", str(tmp_path / "p.gif"))
    assert res.exit_code == 2 and "no mode shapes" in res.output and not (tmp_path / "p.gif").exists()


def test_unknown_run_model_is_exit_2_and_suggests_override(tmp_path):
    run = write_results(tmp_path / "res", model_name="flm9", source_hash="1" * 64)
    res = invoke("animate", str(run))
    assert res.exit_code == 2 and "no model named 'flm9'" in res.output and "--model" in res.output


def test_state_mismatch_is_exit_2(tmp_path):
    run = write_results(tmp_path / "res", header=["t", "u", "theta", "theta_dot", "delta1", "delta1_dot"])
    res = invoke("animate", str(run))
    assert res.exit_code == 2 and "has states" in res.output


@pytest.mark.parametrize("args, match", [
    (["--fps", "0"], "--fps must be > 0"),
    (["--speed", "-1"], "--speed must be > 0"),
    (["--exaggerate", "0"], "--exaggerate must be > 0"),
    (["--start", "5"], "outside the run"),
    (["--fps", "1e6"], "exceed"),
    (["--out", "arm.avi"], "must end in .gif or .mp4"),
])
def test_bad_options_are_exit_2(run_dir, args, match):
    res = invoke("animate", str(run_dir), *args)
    assert res.exit_code == 2 and "error:" in res.output and match in res.output


def test_mp4_without_ffmpeg_suggests_gif(run_dir, tmp_path):
    res = invoke("animate", str(run_dir), "--out", str(tmp_path / "arm.mp4"), env={"PATH": str(tmp_path)})
    assert res.exit_code == 2 and "ffmpeg" in res.output and "arm.gif" in res.output
    assert not (tmp_path / "arm.mp4").exists()


# --- mode shapes --------------------------------------------------------------


@pytest.mark.parametrize("name", ["flm2", "flm2_hub"])
def test_linearised_frequencies_match_the_published_ones(name):
    model = load_model(name)
    lm = linearised_modes(model)
    assert lm.rigid.tolist() == [True] + [False] * model.n_modes and lm.frequencies_hz[0] == 0
    np.testing.assert_allclose(lm.flexible_hz, model.natural_frequencies_hz, rtol=1e-9, atol=0)


@pytest.mark.parametrize("name", ["flm2", "flm2_hub"])
def test_drawn_mode_shapes_are_orthogonal_in_the_beams_energy(name):
    """Quadrature of the drawn shapes w_k(s) over the beam: the kinetic inner product
    I_H w_j'(0) w_k'(0) + rho A int w_j w_k ds is the identity (M0-normalised modes) and
    EI int w_j'' w_k'' ds is diag(omega_k^2)."""
    model = load_model(name)
    p = model.params["links"][0]
    rho_a = p["density"] * p["width"] * p["height"]
    ei = p["youngs_modulus"] * p["second_moment"]
    L = p["length"]
    lm = linearised_modes(model)
    n = 4001  # the drawn shapes at n stations, integrated by Simpson's rule
    s = np.linspace(0.0, L, n)
    shapes = np.array([mode_deflection(model, v, n)[1] for v in lm.vectors.T])
    np.testing.assert_allclose(mode_deflection(model, lm.vectors[:, 0], n)[0], s, atol=1e-15)
    curv = np.array([np.tensordot(v[1:], model.module.mode_shapes(s, 2, 1), axes=(0, 0)) for v in lm.vectors.T])
    slope0 = lm.vectors[0]  # w'(0) = theta + sum phi_i'(0) delta_i and phi_i'(0) = 0
    np.testing.assert_allclose(model.module.mode_shapes(np.array([0.0]), 1, 1), 0.0, atol=1e-12)
    from scipy.integrate import simpson

    def quad(a, b):
        return simpson(a[:, None] * b[None], x=s, axis=-1)
    mass = p["hub_inertia"] * np.outer(slope0, slope0) + rho_a * quad(shapes, shapes)
    stiff = ei * quad(curv, curv)
    np.testing.assert_allclose(mass, np.eye(model.n_modes + 1), atol=1e-9)
    np.testing.assert_allclose(stiff, np.diag((2 * np.pi * lm.frequencies_hz) ** 2), rtol=1e-9, atol=1e-6)


def test_hub_exact_modes_are_its_assumed_shapes():
    """The hub-exact family holds the exact modes: linearised mode k moves delta_k alone
    and its frequency is the exact hub-beam one."""
    model = load_model("flm2_hub")
    lm = linearised_modes(model)
    d = np.abs(lm.vectors[1:, ~lm.rigid])
    off = d - np.diag(np.diag(d))
    assert np.max(off) < 1e-9 * np.max(d)
    np.testing.assert_allclose(lm.flexible_hz, model.module.EXACT_FREQUENCIES_HZ, rtol=1e-9)


def test_modes_cli_writes_png_and_prints_the_table(tmp_path):
    out = tmp_path / "modes.png"
    res = invoke("modes", "--model", "flm2", "--model", "flm2_hub", "--out", str(out))
    assert res.exit_code == 0, res.output
    assert "13.404184" in res.output and "35.315850" in res.output and "rigid" in res.output
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size[1] > im.size[0] * 0.6  # two rows of panels


def test_modes_of_the_paper_model_is_exit_2(tmp_path):
    res = invoke("modes", "--model", "paper", "--out", str(tmp_path / "m.png"))
    assert res.exit_code == 2 and "cannot be drawn" in res.output and not (tmp_path / "m.png").exists()


def test_modes_bad_suffix_is_exit_2(tmp_path):
    res = invoke("modes", "--model", "flm2", "--out", str(tmp_path / "m.jpg"))
    assert res.exit_code == 2 and "must end in .png" in res.output


# --- chains of links (generated/arm2, a short compiled closed-loop run) -------

CHAIN_REFS = (1.57, -0.785)


@pytest.fixture(scope="module")
def chain_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("chain") / "arm2-run"
    res = invoke("simulate", "--model", "arm2", "--reference", ",".join(map(str, CHAIN_REFS)), "--case", "all",
                 "--backend", "c", "--solver", "fast", "--duration", "0.3", "--no-figures", "--out", str(out))
    assert res.exit_code == 0, res.output
    return out


def test_chain_csv_loads_every_joint_torque(chain_run):
    results = load_results(chain_run, "kf-hub")
    raw = np.loadtxt(chain_run / "kf-hub.csv", delimiter=",", skiprows=1)
    header = (chain_run / "kf-hub.csv").read_text().splitlines()[0].split(",")
    assert results.input_names == ("u1", "u2") and results.u.shape == (len(raw), 2)
    np.testing.assert_array_equal(results.u, raw[:, [header.index("u1"), header.index("u2")]])
    assert results.state_names == tuple(load_model("arm2").state_names)  # the _hat columns are not states
    np.testing.assert_array_equal(results.x[:, 2], raw[:, header.index("theta2")])
    assert results.joint_references == CHAIN_REFS


def test_chain_scene_draws_links_reference_arm_and_joint_torques(chain_run):
    results = load_results(chain_run, "sdre")
    model, notes = results_model(results)
    assert notes == []
    clip = make_clip(results, model, fps=20, speed=1.0, exaggerate=5.0, n_points=21)
    scene = Scene(model, clip, results, n_points=21, dpi=40)
    mod = model.module
    deltas = [i for idx in mod.LINK_MODE_STATES for i in idx]
    for k in (0, len(clip.times) // 2, len(clip.times) - 1):
        scene.frame(k)
        x = clip.states[k]
        xk = x.copy()
        xk[deltas] *= 5.0  # exaggeration = the chain at 5 x every delta
        assert len(scene.links) == 2
        np.testing.assert_allclose(scene.links[1].get_xydata()[-1], mod.tip_position(xk), atol=1e-12)
        np.testing.assert_allclose(scene.links[1].get_xydata()[0], scene.joints.get_offsets()[0], atol=1e-15)
        np.testing.assert_allclose(scene.trace.get_xydata()[-1], mod.tip_position(xk), atol=1e-12)
        np.testing.assert_allclose(scene.udot.get_ydata(), [np.interp(clip.times[k], results.t, results.u[:, j])
                                                            for j in range(2)], atol=1e-12)
        assert scene.angle.get_text() == f"theta1 = {x[0]:+.4f}, theta2 = {x[2]:+.4f} rad"
    # the reference: the rigid arm at the reference joint angles, written out here, and its tip
    L1, L2 = (lp["length"] for lp in model.params["links"])
    p2 = L1 * np.exp(1j * CHAIN_REFS[0])
    tip = p2 + L2 * np.exp(1j * sum(CHAIN_REFS))
    lines = {ln.get_label(): ln for ln in scene.ax.get_lines()}
    ref = lines["reference 1.57, -0.785 rad"].get_xydata()
    np.testing.assert_allclose(ref, [[0, 0], [p2.real, p2.imag], [tip.real, tip.imag]], atol=1e-12)
    np.testing.assert_allclose(lines["target tip"].get_xydata(), [[tip.real, tip.imag]], atol=1e-12)
    torque_lines = [ln for ln in scene.axu.get_lines() if ln.get_label() in ("tau1", "tau2")]
    assert len(torque_lines) == 2
    for j, ln in enumerate(torque_lines):
        np.testing.assert_array_equal(ln.get_ydata(), results.u[:, j])
    scene.close()


def test_chain_cli_writes_a_gif(chain_run, tmp_path):
    out = tmp_path / "arm2.gif"
    res = invoke("animate", str(chain_run), "--fps", "20", "--out", str(out), "--dpi", "40")
    assert res.exit_code == 0, res.output
    assert "7 frames" in res.output  # t = 0, 0.05, ..., 0.3 s
    assert out.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 7 and im.info["duration"] == 50
    res = invoke("animate", str(chain_run), "--case", "kf-full", "--fps", "10", "--dpi", "30")
    assert res.exit_code == 0, res.output
    with Image.open(chain_run / "animation-kf-full.gif") as im:
        assert im.n_frames == 4


def test_chain_run_with_a_single_link_model_is_exit_2(chain_run, tmp_path):
    res = invoke("animate", str(chain_run), "--model", "flm2", "--out", str(tmp_path / "a.gif"))
    assert res.exit_code == 2 and "has states" in res.output and not (tmp_path / "a.gif").exists()


def test_chain_rest_modes_are_orthonormal_in_the_chains_own_energy():
    """The drawn chain modes w(sigma) against the linearised chain energy written out here:
    T = 1/2 [sum_i rho A_i int w_i'^2 + J_h,i A_i'^2 + m_joint,i w(joint i)'^2 + m_p w_tip'^2
    + J_p (A_n + v_n'(L_n))'^2] (A_i the link frames' rotations, from the SLOPE constants) is the
    identity on the M0-normalised modes and sum_i EI_i int w_i''^2 is diag(omega^2)."""
    from scipy.integrate import simpson

    model = load_model("arm2")
    mod, p = model.module, model.params
    lm = linearised_modes(model)
    assert lm.rigid.tolist() == [True, True] + [False] * 4  # one rigid mode per free joint
    np.testing.assert_allclose(lm.flexible_hz, model.natural_frequencies_hz, rtol=1e-9)
    n, nc = 2001, lm.vectors.shape[0]
    shapes = np.array([mode_deflection(model, v, n)[1] for v in lm.vectors.T])
    sigma = mode_deflection(model, lm.vectors[:, 0], n)[0]
    v = lm.vectors  # q = [theta1, theta2, delta1_1, delta1_2, delta2_1, delta2_2]
    a1 = v[0]
    a2 = a1 + mod.SLOPE_1_1 * v[2] + mod.SLOPE_1_2 * v[3] + v[1]
    tip_slope = a2 + mod.SLOPE_2_1 * v[4] + mod.SLOPE_2_2 * v[5]
    mass, stiff = np.zeros((nc, nc)), np.zeros((nc, nc))
    for i, (lp, a) in enumerate(zip(p["links"], (a1, a2))):
        s = np.linspace(0.0, lp["length"], n)
        w = shapes[:, i * n:(i + 1) * n]
        np.testing.assert_allclose(sigma[i * n:(i + 1) * n], s + i * p["links"][0]["length"], atol=1e-15)
        mass += lp["density"] * lp["width"] * lp["height"] * simpson(w[:, None] * w[None], x=s, axis=-1)
        mass += lp["hub_inertia"] * np.outer(a, a) + lp.get("joint_mass", 0.0) * np.outer(w[:, 0], w[:, 0])
        curv = v[[j // 2 for j in mod.LINK_MODE_STATES[i]]].T @ mod.mode_shapes(s, 2, i + 1)
        stiff += lp["youngs_modulus"] * lp["second_moment"] * simpson(curv[:, None] * curv[None], x=s, axis=-1)
    mass += p["payload_mass"] * np.outer(shapes[:, -1], shapes[:, -1]) + p["payload_inertia"] * np.outer(
        tip_slope, tip_slope)
    np.testing.assert_allclose(mass, np.eye(nc), atol=1e-9)
    np.testing.assert_allclose(stiff, np.diag((2 * np.pi * lm.frequencies_hz) ** 2), rtol=1e-9, atol=1e-6)
    # the drawn shape is continuous through the joint
    np.testing.assert_allclose(shapes[:, n - 1], shapes[:, n], atol=1e-15)


def test_modes_cli_on_a_chain_writes_png_and_lists_both_rigid_modes(tmp_path):
    out = tmp_path / "modes.png"
    res = invoke("modes", "--model", "arm2", "--out", str(out))
    assert res.exit_code == 0, res.output
    assert "internal error" not in res.output
    rows = [ln.split() for ln in res.output.splitlines() if ln.startswith("arm2")]
    assert [r[2] for r in rows] == ["rigid", "rigid", "1", "2", "3", "4"]
    np.testing.assert_allclose([float(r[3]) for r in rows[2:]], load_model("arm2").natural_frequencies_hz,
                               atol=1e-6)
    with Image.open(out) as im:
        assert im.format == "PNG"
