"""Animations of a recorded run: the deforming arm, its tip trace, the reference and the hub torque.

:func:`animate` (the library function of ``flmgen animate``) reads one case of a
``flmgen simulate`` folder (:mod:`flmgen.plots.results`), finds the model it is
drawn with (:mod:`flmgen.plots.results_model`), chooses the frames
(:mod:`flmgen.plots.clip`), draws them (:mod:`flmgen.plots.scene`) and writes
them to a file flmgen owns (:mod:`flmgen.plots.owned_files`). GIF is written
with Pillow; MP4 needs an ``ffmpeg`` binary on the PATH.

Incomplete runs
    A case marked incomplete in ``metrics.json`` is drawn as far as it goes,
    with a notice.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from flmgen.errors import ParameterError
from flmgen.plots.clip import Clip, make_clip
from flmgen.plots.owned_files import atomic_file, check_output, owner_comment
from flmgen.plots.results import Results, finite_number, load_results
from flmgen.plots.results_model import results_model
from flmgen.plots.scene import Scene


def _write_gif(scene: Scene, path: Path) -> None:
    """All frames as one looping GIF (Pillow), one shared palette, ``1000 / fps`` ms per frame.

    GIF stores frame durations in 1/100 s, so the playback rate is exact for
    fps dividing 100 (10, 20, 25, 50) and rounded otherwise. The file carries
    :func:`owner_comment` in a comment extension.
    """
    from PIL import Image

    n = len(scene.clip.times)
    first = Image.fromarray(scene.frame(0)[..., :3])
    # a palette from the first and last frames (all the colours the artists use)
    last = Image.fromarray(scene.frame(n - 1)[..., :3]) if n > 1 else first
    both = Image.new("RGB", (first.width, 2 * first.height))
    both.paste(first, (0, 0))
    both.paste(last, (0, first.height))
    palette = both.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    frames = [first.quantize(palette=palette, dither=Image.Dither.NONE)]
    for k in range(1, n):
        img = Image.fromarray(scene.frame(k)[..., :3])
        frames.append(img.quantize(palette=palette, dither=Image.Dither.NONE))
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:], duration=1000.0 / scene.clip.fps,
                   loop=0, optimize=False, comment=owner_comment("flmgen animate").encode())


def _write_mp4(scene: Scene, path: Path) -> None:
    """All frames piped as raw RGBA into ``ffmpeg`` (H.264, yuv420p), with :func:`owner_comment` as ``comment``."""
    import subprocess

    w, h = scene.size
    cmd = [shutil.which("ffmpeg") or "ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
           "-s", f"{w}x{h}", "-r", f"{scene.clip.fps:g}", "-i", "-", "-an", "-vf",
           "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-vcodec", "libx264", "-pix_fmt", "yuv420p",
           "-metadata", f"comment={owner_comment('flmgen animate')}", "-f", "mp4", str(path)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for k in range(len(scene.clip.times)):
            proc.stdin.write(scene.frame(k).tobytes())
        proc.stdin.close()
    except BrokenPipeError:
        pass
    finally:
        err = proc.stderr.read().decode(errors="replace").strip()
        rc = proc.wait()
    if rc != 0:
        raise ParameterError(f"ffmpeg failed (exit {rc}): {err.splitlines()[-1] if err else 'no message'}")


def render(scene: Scene, out: str | os.PathLike, force: bool = False) -> Path:
    """Write every frame of *scene* to *out* (``.gif`` via Pillow, ``.mp4`` via ffmpeg), atomically.

    The file is written beside *out* under a temporary name and renamed at the
    end (:func:`atomic_file`), so a failure leaves any previous *out* untouched.
    An existing *out* flmgen did not write is refused unless *force*.
    """
    out = check_output(out, force)
    with atomic_file(out, "flmgen animate", force) as tmp:
        (_write_gif if out.suffix.lower() == ".gif" else _write_mp4)(scene, tmp)
    return out


def _short_csv_note(results: Results) -> list[str]:
    """A note when a complete run's CSV ends more than 1.5 recording intervals before its duration.

    (A file cut off exactly at the end of a row reads as a shorter run.)
    """
    scenario = results.metrics.get("scenario")
    scenario = scenario if isinstance(scenario, dict) else {}
    options = scenario.get("options")
    duration = finite_number(scenario.get("duration"))
    rate = finite_number(options.get("record_rate_hz")) if isinstance(options, dict) else None
    if duration is None or rate is None or rate <= 0 or results.t[-1] >= duration - 1.5 / rate:
        return []
    return [f"{results.case}.csv ends at t = {results.t[-1]:g} s but the run lasted {duration:g} s (metrics.json) "
            "and is not marked incomplete: the file may have been cut off; drawing the rows it holds"]


def animate(results_dir, case: str = "sdre", out=None, model_name: str | None = None, fps: float = 20.0,
            speed: float = 1.0, start: float | None = None, duration: float | None = None,
            exaggerate: float | None = None, n_points: int = 61, dpi: int = 100,
            force: bool = False) -> tuple[Path, Clip, list]:
    """Animate one case of a results folder; returns ``(path written, clip, notes)``.

    *out* defaults to ``RESULTS_DIR/animation-<case>.gif``; an existing file
    there that flmgen did not write is refused unless *force*. The notes say
    how the model was found (:func:`results_model`) and whether the run is
    incomplete. See :func:`make_clip` and :class:`Scene` for the other
    parameters.
    """
    results = load_results(results_dir, case)
    out = check_output(Path(results_dir) / f"animation-{case}.gif" if out is None else out, force)
    model, notes = results_model(results, model_name)
    if results.incomplete:
        notes.append(f"the run is incomplete ({case} is marked incomplete in metrics.json): {results.stop}; "
                     f"drawing the {len(results.t)} rows written, up to t = {results.t[-1]:g} s")
    else:
        notes += _short_csv_note(results)
    clip = make_clip(results, model, fps=fps, speed=speed, start=start, duration=duration,
                     exaggerate=exaggerate, n_points=n_points)
    scene = Scene(model, clip, results, n_points=n_points, dpi=dpi)
    try:
        path = render(scene, out, force)
    finally:
        scene.close()
    return path, clip, notes
