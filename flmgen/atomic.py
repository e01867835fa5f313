"""Write a whole output folder atomically: fill a temporary sibling, then swap it into place.

Used by ``flmgen derive`` (generated models), ``flmgen simulate`` and
``flmgen compare-paper``: a failure half-way leaves the previous folder (or
nothing) in place, never a half-written one.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from flmgen.errors import ParameterError


@contextlib.contextmanager
def atomic_folder(dest: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh temporary folder beside *dest*; on success it replaces *dest* whole.

    The temporary folder gets the permissions a plain ``mkdir`` would (mkdtemp
    makes it private). On any exception it is removed and *dest* is untouched.
    """
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise ParameterError(f"{dest} exists and is not a folder")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.tmp-", dir=dest.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    try:
        yield tmp
        old = None
        if dest.exists():
            old = dest.parent / f".{dest.name}.old-{os.getpid()}"
            os.replace(dest, old)
        os.replace(tmp, dest)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
