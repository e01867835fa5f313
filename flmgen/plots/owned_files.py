"""The output files flmgen owns: the comment that marks them, the check before replacing one, atomic writes.

Every image and video flmgen writes (:mod:`flmgen.plots.animate`, :mod:`flmgen.plots.mode_plot`)
carries the comment :func:`owner_comment` inside the file (GIF comment
extension, PNG ``tEXt`` ``Comment``, MP4 ``(c)cmt`` item (0xA9 'cmt') as
``ffmpeg -metadata comment=...`` writes it). An existing ``--out`` is
replaced only if it carries that comment (:func:`is_flmgen_file`, read
from the file's content, whatever its name) or with ``force``; anything
else is refused before any frame is drawn. Writes go through
:func:`atomic_file`.
"""

from __future__ import annotations

import contextlib
import os
import re
import struct
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import flmgen
from flmgen.atomic import PARENT_LOCKS, fault_point, flock
from flmgen.errors import ParameterError
from flmgen.plots.scene import ffmpeg_available

FORMATS = (".gif", ".mp4")
#: Every image or video flmgen writes carries a comment starting with this (:func:`owner_comment`).
OWNER_PREFIX = "written by flmgen "


def owner_comment(command: str) -> str:
    """The comment a file written by *command* (``"flmgen animate"``, ``"flmgen modes"``) carries.

    Deterministic for one flmgen version (no time, no pid), so re-rendering the
    same frames gives the same bytes.
    """
    return f"{OWNER_PREFIX}{command.removeprefix('flmgen ')} (flmgen {flmgen.__version__})"


#: Longest comment read from a file (bytes); a longer one is not flmgen's.
_MAX_COMMENT = 4096
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _gif_comment(fh: BinaryIO) -> str | None:
    """The first comment extension before a GIF's first image, or None."""
    head = fh.read(13)
    if len(head) < 13:
        return None
    if head[10] & 0x80:  # global colour table
        fh.seek(3 * (2 << (head[10] & 7)), os.SEEK_CUR)
    for _ in range(64):  # extension blocks before the first image (application, comment, graphic control)
        if fh.read(1) != b"!":
            return None  # an image descriptor, the trailer or garbage: no comment first
        label = fh.read(1)
        body = b""
        while True:
            size = fh.read(1)
            if not size:
                return None
            if size == b"\0":
                break
            chunk = fh.read(size[0])
            if len(chunk) < size[0]:
                return None
            if len(body) < _MAX_COMMENT:
                body += chunk
        if label == b"\xfe":
            return body.decode("utf-8", "replace")
    return None


def _png_comment(fh: BinaryIO) -> str | None:
    """The ``tEXt`` chunk with keyword ``Comment`` before a PNG's image data, or None."""
    fh.read(len(_PNG_SIGNATURE))
    for _ in range(256):
        head = fh.read(8)
        if len(head) < 8:
            return None
        n, kind = struct.unpack(">I4s", head)
        if kind in (b"IDAT", b"IEND"):
            return None
        if kind == b"tEXt" and n <= _MAX_COMMENT:
            body = fh.read(n)
            if len(body) < n:
                return None
            key, _, text = body.partition(b"\0")
            if key == b"Comment":
                return text.decode("latin-1")
            fh.seek(4, os.SEEK_CUR)
        else:
            fh.seek(n + 4, os.SEEK_CUR)
    return None


def _boxes(fh: BinaryIO, start: int, end: int) -> Iterator[tuple[bytes, int, int]]:
    """The ISO base-media boxes in ``[start, end)`` of *fh*: ``(type, payload start, payload end)``.

    Stops at a box that does not fit (a truncated or damaged file).
    """
    pos = start
    while pos + 8 <= end:
        fh.seek(pos)
        head = fh.read(8)
        if len(head) < 8:
            return
        size, kind = struct.unpack(">I4s", head)
        skip = 8
        if size == 1:
            ext = fh.read(8)
            if len(ext) < 8:
                return
            size, skip = struct.unpack(">Q", ext)[0], 16
        elif size == 0:
            size = end - pos
        if size < skip or pos + size > end:
            return
        yield kind, pos + skip, pos + size
        pos += size


def _child(fh: BinaryIO, start: int, end: int, kind: bytes) -> tuple[int, int] | None:
    return next(((a, b) for k, a, b in _boxes(fh, start, end) if k == kind), None)


def _mp4_comment(fh: BinaryIO) -> str | None:
    """The ``moov/udta/meta/ilst/(c)cmt/data`` text of an MP4 (where ffmpeg writes ``comment``), or None."""
    end = os.fstat(fh.fileno()).st_size
    box = (0, end)
    for kind in (b"moov", b"udta", b"meta"):
        box = _child(fh, *box, kind)
        if box is None:
            return None
    fh.seek(box[0])
    if fh.read(4) == b"\0\0\0\0":  # meta as a full box (version 0, flags 0), as the mp4 muxer writes it
        box = (box[0] + 4, box[1])
    for kind in (b"ilst", b"\xa9cmt", b"data"):
        box = _child(fh, *box, kind)
        if box is None:
            return None
    start, stop = box
    if not 8 <= stop - start <= 8 + _MAX_COMMENT:
        return None
    fh.seek(start + 8)  # after the value type and the locale
    return fh.read(stop - start - 8).decode("utf-8", "replace")


def file_comment(path: str | os.PathLike) -> str | None:
    """The comment embedded in a GIF, PNG or MP4 file, or None (also for other files and damaged ones).

    The format is told by the file's first bytes, not its name. Only the
    header part is read (up to the first image of a GIF or PNG; an MP4's
    ``moov`` box).
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(12)
            fh.seek(0)
            if head[:6] in (b"GIF87a", b"GIF89a"):
                return _gif_comment(fh)
            if head[:8] == _PNG_SIGNATURE:
                return _png_comment(fh)
            if head[4:8] == b"ftyp":
                return _mp4_comment(fh)
    except (OSError, struct.error, OverflowError, ValueError):
        return None
    return None


def is_flmgen_file(path: str | os.PathLike) -> bool:
    """True if *path* is a regular file flmgen wrote (its embedded comment starts with :data:`OWNER_PREFIX`)."""
    p = Path(path)
    if not p.is_file():  # never open a FIFO or device to look
        return False
    comment = file_comment(p)
    return comment is not None and comment.startswith(OWNER_PREFIX)


def check_replaceable(out: str | os.PathLike, force: bool = False) -> Path:
    """Refuse an output file flmgen must not replace; return the file to write.

    Parameters
    ----------
    out : path-like
        The ``--out`` file. A symlink is followed: the file it points to is
        replaced, the link is kept.
    force : bool
        Replace an existing regular file even if flmgen did not write it.

    Returns
    -------
    Path
        *out* made absolute with symlinks resolved.

    Raises
    ------
    ParameterError
        *out* is a folder or another non-regular file (even with *force*), or
        an existing file without flmgen's comment (:func:`is_flmgen_file`)
        and *force* is false.
    """
    target = Path(os.path.realpath(os.path.abspath(os.fspath(out))))
    if target.is_dir():
        raise ParameterError(f"--out {out} is a folder")
    if not (target.exists() or target.is_symlink()):
        return target
    if not target.is_file():
        raise ParameterError(f"--out {out} exists and is not a regular file; remove it or choose another --out")
    if not force and not is_flmgen_file(target):
        raise ParameterError(
            f"--out {out} exists and was not written by flmgen (it carries no '{OWNER_PREFIX}...' comment); "
            "flmgen never overwrites a file it did not write: choose another --out, or pass --force to "
            "overwrite it")
    return target


def check_output(out: str | os.PathLike, force: bool = False) -> Path:
    """Validate the output path: a ``.gif`` or ``.mp4`` file (MP4 only with ffmpeg) flmgen may replace.

    Raises
    ------
    ParameterError
        Unknown suffix, a folder in the way, MP4 without ffmpeg, or an existing
        file flmgen did not write (without *force*; :func:`check_replaceable`).
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ParameterError(f"--out must end in .gif or .mp4, got {out.name!r}")
    if out.is_dir():
        raise ParameterError(f"--out {out} is a folder")
    if suffix == ".mp4" and not ffmpeg_available():
        raise ParameterError(
            "MP4 output needs an ffmpeg binary on the PATH and none was found; "
            f"write a GIF instead (--out {out.with_suffix('.gif')})"
        )
    check_replaceable(out, force)
    return out


#: Temporary files of :func:`atomic_file` are named ``.NAME.flmgen-tmp-XXXXXXXX`` beside ``NAME``.
_TMP_TAG = ".flmgen-tmp-"
_LEFTOVER = re.compile(r"^\..+\.flmgen-tmp-[A-Za-z0-9_]+$")


def remove_leftovers(folder: str | os.PathLike) -> list[str]:
    """Remove the temporary files killed :func:`atomic_file` writers left in *folder*; return their names.

    Only files named like flmgen's temporary files whose writer is gone (no
    process holds their lock) are removed.
    """
    removed: list[str] = []
    try:
        entries = sorted(Path(folder).iterdir())
    except OSError:
        return removed
    for p in entries:
        if not _LEFTOVER.match(p.name) or p.is_symlink() or not p.is_file():
            continue
        try:
            fd = os.open(p, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
        except OSError:
            continue
        try:
            if flock(fd, blocking=False):
                p.unlink()
                removed.append(p.name)
        except OSError:
            continue
        finally:
            os.close(fd)
    return removed


@contextlib.contextmanager
def atomic_file(dest: str | os.PathLike, what: str = "flmgen", force: bool = False) -> Iterator[Path]:
    """Yield a temporary file name beside *dest*; on success the file replaces *dest* in one rename.

    Parameters
    ----------
    dest : path-like
        The output file; a symlink is followed (the file it points to is
        replaced). Checked with :func:`check_replaceable` before the temporary
        file is made and again right before the rename.
    what : str
        The writing command, for messages.
    force : bool
        Replace a file flmgen did not write.

    Notes
    -----
    The temporary file ``.NAME.flmgen-tmp-XXXXXXXX`` is created in *dest*'s
    folder (so the rename is atomic) and locked (``flock``) while it is being
    written. On an exception it is removed and *dest* is untouched; an
    :class:`OSError` becomes a :class:`ParameterError` naming *dest*. A killed
    process leaves *dest* as it was and its temporary file, which the next
    write into that folder removes (:func:`remove_leftovers`).
    ``FLMGEN_FAULT_INJECT=swap:file-written`` SIGKILLs the process once the
    temporary file is complete, right before the rename (tests).
    """
    target = check_replaceable(dest, force)
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        with PARENT_LOCKS.hold(parent):  # no clean-up between another writer's mkstemp and its lock
            remove_leftovers(parent)
            fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}{_TMP_TAG}", dir=parent)
            flock(fd, blocking=False)
    except OSError as exc:
        raise ParameterError(f"cannot write {dest} ({what}): {exc.strerror or exc}") from exc
    tmp = Path(tmp_name)
    try:
        yield tmp
        fault_point("file-written")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        target = check_replaceable(dest, force)
        os.replace(tmp, target)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ParameterError(f"cannot write {dest} ({what}): {exc.strerror or exc}") from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        os.close(fd)
