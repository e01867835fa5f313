"""Write a whole output folder atomically, never deleting what flmgen did not write.

Used by ``flmgen derive`` (model folders), ``flmgen simulate`` and
``flmgen compare-paper``. The contract:

Ownership
    Every folder flmgen writes holds a marker file :data:`MARKER`
    (``.flmgen-output``) whose deterministic text (:func:`marker_text`) says
    which command wrote it; no timestamps or pids, so committed model folders
    stay byte-for-byte reproducible. An existing folder is replaced only if it
    is empty, carries the marker, or is recognised as written by an older
    flmgen that did not write markers (migration, :func:`is_flmgen_folder`):
    a model folder whose ``model.json`` names ``flmgen`` as generator and the
    folder's name as model name, or a simulate / compare-paper result folder
    whose ``metrics.json`` has flmgen's layout -- in both cases only when
    every other entry is a file such a run writes. Anything else is refused
    with :class:`~flmgen.errors.ParameterError` before a byte is written.

Pre-flight
    :func:`check_destination` refuses, besides foreign folders: ``/``, the
    home folder and its ancestors, the working directory and its ancestors
    (so ``.`` and ``..``; symlinks are resolved), an existing non-folder, and
    a location where nothing can be created (probed by creating and removing
    a temporary entry in the nearest existing ancestor, which also catches
    root on a read-only file system). The CLI calls it before any simulation;
    :func:`atomic_folder` calls it again (and once more under the lock right
    before the swap).

Swap
    The new content is filled into a sibling ``.NAME.tmp-XXXXXXXX`` (marker
    written first). On Linux the complete temporary folder and the destination
    are then exchanged in one ``renameat2(RENAME_EXCHANGE)`` call, so at every
    instant the destination name holds either the complete old or the
    complete new folder; the old one, now under the temporary name, is then
    removed (marker last). Where the exchange is unsupported (other OS, old
    kernel or libc, some file systems) two renames are used: the old folder
    goes to ``.NAME.old-XXXXXXXX``, the new one into place; a process killed
    between the two leaves no folder under the name for a moment, and the
    next write restores the old folder (see Recovery). A symlinked
    destination is followed: the folder it points to is replaced, the link
    is kept.

Recovery
    At the start of every write into a parent folder, leftovers of killed runs
    in that parent (for any destination name) are cleaned: ``.NAME.tmp-*``
    folders whose writer is gone are removed; if ``NAME`` is missing, the
    newest ``.NAME.old-*`` is renamed back to ``NAME``, any other is removed.
    Leftovers are only removed when they are empty or flmgen-owned (as
    above), never otherwise.

Locking
    Writers of one parent folder are serialised by ``flock`` on a descriptor
    of the parent directory itself (held while recovering + creating the
    temporary folder, and while swapping + removing the old folder), so no
    lock file is left anywhere. A writer also holds ``flock`` on its own
    temporary folder while filling it, which tells a concurrent recovery that
    the folder is alive. Concurrent writers to one destination therefore all
    succeed; the last swap wins and nothing is left beside the destination.
    On a file system without ``flock`` (some network mounts) writes proceed
    unlocked.

Fault injection (tests)
    ``FLMGEN_FAULT_INJECT=swap:<point>[,swap:<point>...]`` makes the process
    SIGKILL itself at the named point of :data:`FAULT_POINTS`.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fnmatch
import functools
import json
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

from flmgen.errors import ParameterError

#: name of the ownership marker file in every folder flmgen writes
MARKER = ".flmgen-output"

#: where ``FLMGEN_FAULT_INJECT=swap:<point>`` can kill the process (in order):
#: after the temporary folder and its marker exist; after the caller filled it;
#: under the lock right before the swap; after the exchange (new folder in
#: place, old under the temporary name); between the two renames of the
#: fallback (old moved away, new not yet in place); after the fallback's second
#: rename; after the first entry of the old folder was removed.
FAULT_POINTS = ("tmp-created", "filled", "locked", "exchanged", "renamed-old", "renamed-new", "removing-old")

_LEFTOVER = re.compile(r"^\.(?P<name>.+)\.(?P<kind>tmp|old)-[A-Za-z0-9_]+$")
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def marker_text(what: str = "flmgen") -> str:
    """Content of the marker file: deterministic (no time, no pid), ends with a newline.

    Parameters
    ----------
    what : str
        The command that wrote the folder, e.g. ``"flmgen simulate"``.
    """
    return (f"written by {what}; do not put your own files here: "
            "flmgen replaces this folder whole\n")


# --------------------------------------------------------------------------- ownership

def _json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _all_match(folder: Path, files: tuple[str, ...], dirs: tuple[str, ...] = (), subfolder=None) -> bool:
    """Every entry of *folder* is a file matching *files*, a folder matching *dirs*,
    or a folder accepted by *subfolder*."""
    for p in folder.iterdir():
        if p.is_symlink():
            return False
        if p.is_file():
            if not any(fnmatch.fnmatchcase(p.name, f) for f in files):
                return False
        elif p.is_dir():
            if not (any(fnmatch.fnmatchcase(p.name, d) for d in dirs) or (subfolder and subfolder(p))):
                return False
        else:
            return False
    return True


def _legacy_model(folder: Path, name: str) -> bool:
    desc = _json(folder / "model.json")
    if not (isinstance(desc, dict) and isinstance(desc.get("generator"), dict)
            and desc["generator"].get("name") == "flmgen" and desc.get("name") == name):
        return False
    return _all_match(folder, ("model.json", MARKER, f"{name}.*", f"{name}_*.*", "care.c", "care.h"),
                      ("__pycache__",))


def _legacy_simulate(folder: Path) -> bool:
    m = _json(folder / "metrics.json")
    return (isinstance(m, dict) and {"scenario", "cases"} <= set(m)
            and _all_match(folder, ("*.csv", "*.png", "metrics.json", MARKER)))


def _legacy_compare(folder: Path) -> bool:
    m = _json(folder / "metrics.json")
    return (isinstance(m, dict) and {"scenario", "models"} <= set(m)
            and _all_match(folder, ("*.png", "metrics.json", "metrics.txt", MARKER), subfolder=_legacy_simulate))


def is_flmgen_folder(folder: str | os.PathLike, name: str | None = None) -> bool:
    """True if *folder* is a folder flmgen wrote (so it may be replaced or removed whole).

    Parameters
    ----------
    folder : path
    name : str, optional
        The destination name the folder stands for (default: its own name);
        used to recognise a leftover ``.NAME.old-*`` of a legacy model folder.

    Notes
    -----
    A folder with the :data:`MARKER` file is flmgen's. Without it (written by
    flmgen before markers existed), it is flmgen's only if it has the exact
    layout of a legacy model / simulate / compare-paper folder (module
    docstring).
    """
    folder = Path(folder)
    if folder.is_symlink() or not folder.is_dir():
        return False
    if (folder / MARKER).is_file() and not (folder / MARKER).is_symlink():
        return True
    name = name or folder.name
    try:
        return _legacy_model(folder, name) or _legacy_simulate(folder) or _legacy_compare(folder)
    except OSError:
        return False


# --------------------------------------------------------------------------- pre-flight

def _ancestors(p: Path) -> set[Path]:
    return {p, *p.parents}


def _target(dest: str | os.PathLike) -> Path:
    """The absolute destination with symlinks resolved (a link is followed, never replaced)."""
    return Path(os.path.realpath(os.path.abspath(os.fspath(dest))))


def _probe(folder: Path) -> None:
    """Create and remove a temporary entry in *folder*; raise OSError if impossible."""
    probe = tempfile.mkdtemp(prefix=".flmgen-probe-", dir=folder)
    os.rmdir(probe)


def check_destination(dest: str | os.PathLike, what: str = "flmgen") -> Path:
    """Refuse an output folder flmgen must not (or cannot) replace; return it resolved.

    Call it before any long computation whose result goes to *dest*.

    Parameters
    ----------
    dest : path
        The output folder (need not exist).
    what : str
        The command, for the message (e.g. ``"flmgen simulate"``).

    Returns
    -------
    Path
        *dest* made absolute with symlinks resolved.

    Raises
    ------
    ParameterError
        *dest* is ``/``, the home folder or an ancestor of it, the working
        directory or an ancestor of it; exists and is not a folder; is a
        non-empty folder not written by flmgen; or lies where nothing can be
        created. The message names the folder and says what to do.
    """
    shown = os.fspath(dest)
    target = _target(dest)
    try:
        cwd = Path(os.path.realpath(os.getcwd()))
    except OSError:
        cwd = None
    home = Path(os.path.realpath(os.path.expanduser("~")))
    reason = None
    if target == Path(target.anchor):
        reason = "the root folder"
    elif cwd is not None and target in _ancestors(cwd):
        reason = "the working directory" if target == cwd else "an ancestor of the working directory"
    elif target in _ancestors(home):
        reason = "the home folder" if target == home else "an ancestor of the home folder"
    if reason:
        raise ParameterError(
            f"refusing to use {shown!s} ({target}) as output folder: it is {reason}, and {what} "
            "replaces its output folder whole; give a new or dedicated folder instead (e.g. --out results/run1)")
    if target.exists() or target.is_symlink():
        if not target.is_dir():
            raise ParameterError(f"output folder {shown} exists and is not a folder; "
                                 "remove it or give another output folder")
        try:
            empty = not any(target.iterdir())
        except OSError as exc:
            raise ParameterError(f"cannot read output folder {shown}: {exc.strerror}; "
                                 "give another output folder") from exc
        if not empty and not is_flmgen_folder(target):
            raise ParameterError(
                f"output folder {shown} exists, is not empty and was not written by flmgen (it has no "
                f"{MARKER} file); {what} replaces its output folder whole and never deletes files it did "
                "not write: give a new or empty folder, or move your files out of it")
    anc = target.parent
    while not (anc.exists() or anc.is_symlink()):
        anc = anc.parent
    if not anc.is_dir():
        raise ParameterError(f"cannot create output folder {shown}: {anc} is not a folder; "
                             "give another output folder")
    try:
        _probe(anc)
    except OSError as exc:
        raise ParameterError(f"cannot create output folder {shown}: {anc} is not writable "
                             f"({exc.strerror or exc}); give an output folder in a writable location") from exc
    return target


# --------------------------------------------------------------------------- locks, faults

def fault_point(point: str) -> None:
    """SIGKILL this process if ``FLMGEN_FAULT_INJECT`` names ``swap:<point>`` (tests only)."""
    spec = os.environ.get("FLMGEN_FAULT_INJECT")
    if spec and f"swap:{point}" in spec.split(","):
        sys.stdout.flush()
        sys.stderr.flush()
        os.kill(os.getpid(), signal.SIGKILL)


def flock(fd: int, blocking: bool = True) -> bool:
    """flock(LOCK_EX) *fd*; False if non-blocking and taken. Where locks are unsupported: True."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no locking
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return False
        if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL, errno.EBADF):
            return True
        raise
    return True


def _open_dir(path: Path) -> int:
    return os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))


class _ParentLocks:
    """Per-process reentrant wrapper around flock on parent directories."""

    def __init__(self) -> None:
        self._guard = threading.Lock()
        self._locks: dict[tuple[int, int], list] = {}  # key -> [RLock, depth, fd]

    @contextlib.contextmanager
    def hold(self, parent: Path) -> Iterator[None]:
        st = os.stat(parent)
        key = (st.st_dev, st.st_ino)
        with self._guard:
            entry = self._locks.setdefault(key, [threading.RLock(), 0, None])
        with entry[0]:
            if entry[1] == 0:
                try:
                    fd = _open_dir(parent)
                except OSError:  # e.g. a write-only drop folder: no lock rather than no output
                    fd = None
                if fd is not None:
                    try:
                        flock(fd)
                    except BaseException:
                        os.close(fd)
                        raise
                entry[2] = fd
            entry[1] += 1
            try:
                yield
            finally:
                entry[1] -= 1
                if entry[1] == 0 and entry[2] is not None:
                    os.close(entry[2])  # closing releases the flock
                    entry[2] = None


#: The process's locks on parent folders: ``with PARENT_LOCKS.hold(parent):`` serialises writers of *parent*.
PARENT_LOCKS = _ParentLocks()


# --------------------------------------------------------------------------- removal, swap

def _remove(path: Path) -> None:
    """Remove flmgen folder *path*, its marker last (a half-removed leftover stays recognisable).

    A legacy folder (no marker) is marked first, for the same reason.
    """
    if not (path / MARKER).is_file():
        (path / MARKER).write_text(marker_text())
    first = True
    for p in sorted(path.iterdir()):
        if p.name == MARKER:
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()
        if first:
            first = False
            fault_point("removing-old")
    with contextlib.suppress(FileNotFoundError):
        (path / MARKER).unlink()
    path.rmdir()


@functools.lru_cache(maxsize=1)
def _renameat2():
    """libc's ``renameat2`` (glibc >= 2.28) or None."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2  # libc is loaded into every CPython
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange *a* and *b* (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    fn = _renameat2()
    if fn is None:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP, getattr(errno, "ENOTSUP", errno.EOPNOTSUPP)):
        return False
    raise OSError(err, os.strerror(err), os.fspath(b))


def _swap(tmp: Path, dest: Path) -> None:
    """Put complete folder *tmp* at *dest*, removing the previous *dest* (lock held)."""
    if not (dest.exists() or dest.is_symlink()):
        os.rename(tmp, dest)
        return
    if _exchange(tmp, dest):
        fault_point("exchanged")
        with contextlib.suppress(OSError):  # a failed clean-up is retried by the next recover()
            _remove(tmp)  # now the old folder
        return
    old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.old-", dir=dest.parent))
    os.rmdir(old)
    os.rename(dest, old)
    fault_point("renamed-old")
    try:
        os.rename(tmp, dest)
    except BaseException:
        os.rename(old, dest)
        raise
    fault_point("renamed-new")
    with contextlib.suppress(OSError):
        _remove(old)


def recover(parent: str | os.PathLike) -> list[str]:
    """Clean leftovers of killed writers in folder *parent* (call with its lock held).

    Returns a list of what was done (``"removed X"`` / ``"restored X"``), for tests
    and messages. Leftovers that are neither empty nor flmgen-owned, and
    temporary folders whose writer still runs, are left alone.
    """
    parent = Path(parent)
    done: list[str] = []
    try:
        entries = sorted(parent.iterdir())
    except OSError:
        return done
    olds: dict[str, list[Path]] = {}
    for p in entries:
        m = _LEFTOVER.match(p.name)
        if not m or p.is_symlink() or not p.is_dir():
            continue
        name = m["name"]
        if m["kind"] == "old":
            olds.setdefault(name, []).append(p)
            continue
        try:
            fd = _open_dir(p)
        except OSError:
            continue
        try:
            if not flock(fd, blocking=False):
                continue  # a live writer is filling it
            if not any(p.iterdir()):
                p.rmdir()
            elif is_flmgen_folder(p, name):
                _remove(p)
            else:
                continue
            done.append(f"removed {p.name}")
        except OSError:
            continue
        finally:
            os.close(fd)
    for name, found in olds.items():
        found = [p for p in found if is_flmgen_folder(p, name) or not any(p.iterdir())]
        found.sort(key=lambda p: p.stat().st_mtime_ns)
        dest = parent / name
        if found and not (dest.exists() or dest.is_symlink()) and any(found[-1].iterdir()):
            os.rename(found.pop(), dest)
            done.append(f"restored {name}")
        for p in found:
            with contextlib.suppress(OSError):
                _remove(p)
                done.append(f"removed {p.name}")
    return done


@contextlib.contextmanager
def atomic_folder(dest: str | os.PathLike, what: str = "flmgen") -> Iterator[Path]:
    """Yield a fresh temporary folder beside *dest*; on success it replaces *dest* whole.

    Parameters
    ----------
    dest : path
        The output folder. See the module docstring for what may be replaced,
        the swap, recovery and locking.
    what : str
        The writing command (``"flmgen derive"``, ...), recorded in the marker.

    Yields
    ------
    Path
        The temporary folder to fill; it already holds the marker file. It has
        the permissions a plain ``mkdir`` would give. On any exception it is
        removed and *dest* is untouched.

    Raises
    ------
    ParameterError
        From :func:`check_destination` (before anything is written), or when
        *dest* became a foreign folder while the caller was filling.
    """
    target = check_destination(dest, what)
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"cannot create output folder {os.fspath(dest)}: {exc.strerror or exc}") from exc
    with contextlib.ExitStack() as alive:
        with PARENT_LOCKS.hold(parent):
            recover(parent)
            tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=parent))
            try:
                # the alive-lock on tmp goes through the same reentrant registry, so a nested
                # atomic_folder(tmp / "sub") in this thread reuses it instead of deadlocking
                alive.enter_context(PARENT_LOCKS.hold(tmp))
                umask = os.umask(0)
                os.umask(umask)
                os.chmod(tmp, 0o777 & ~umask)
                (tmp / MARKER).write_text(marker_text(what))
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
        try:
            fault_point("tmp-created")
            yield tmp
            fault_point("filled")
            if not (tmp / MARKER).is_file():
                (tmp / MARKER).write_text(marker_text(what))
            with PARENT_LOCKS.hold(parent):
                fault_point("locked")
                check_destination(dest, what)
                _swap(tmp, target)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
