"""Find a C compiler and build cached shared libraries / executables.

Builds are placed in a cache directory (``$FLMGEN_CACHE``, else
``~/.cache/flmgen``) under a name keyed by a SHA-256 of the sources, the
headers next to them and in the include directories, the flags, the compiler
command and its ``--version`` text. A build is compiled to a temporary name and
moved into place with :func:`os.replace`, so concurrent processes never see a
half-written library. Failures raise :class:`flmgen.errors.CompilerError`
carrying the compiler's own message.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from flmgen.errors import CompilerError

#: compilers tried, in order, when ``$CC`` is not set
CANDIDATES: tuple[str, ...] = ("cc", "gcc", "clang")
#: flags of every build (the generated C is written to compile cleanly with these)
DEFAULT_FLAGS: tuple[str, ...] = ("-std=c99", "-O2")
#: the strict flag set the generated C and the solver must pass
STRICT_FLAGS: tuple[str, ...] = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic")

_LIB_SUFFIX = {"darwin": ".dylib", "win32": ".dll"}.get(sys.platform, ".so")


def find_compiler() -> list[str]:
    """Return the C compiler command as an argument list.

    ``$CC`` (which may carry arguments, e.g. ``"ccache gcc"``) wins; otherwise
    the first of :data:`CANDIDATES` found on ``PATH``.

    Raises
    ------
    CompilerError
        If ``$CC`` names a program that does not exist, or none is on ``PATH``.
    """
    env = os.environ.get("CC", "").strip()
    if env:
        cmd = shlex.split(env)
        if shutil.which(cmd[0]) is None:
            raise CompilerError(
                f"no C compiler found: $CC={env!r} is not an executable program; "
                "set CC to a C99 compiler (cc, gcc or clang) or unset it"
            )
        return cmd
    for name in CANDIDATES:
        path = shutil.which(name)
        if path is not None:
            return [path]
    raise CompilerError(
        "no C compiler found: none of " + ", ".join(CANDIDATES) + " is on PATH "
        "and $CC is not set; install a C99 compiler (e.g. `apt install gcc`) or set CC"
    )


@functools.lru_cache(maxsize=16)
def _version(cmd: tuple[str, ...]) -> str:
    try:
        out = subprocess.run(
            [*cmd, "--version"], capture_output=True, text=True, timeout=60, check=False
        )
    except OSError as exc:
        raise CompilerError(f"cannot run C compiler {' '.join(cmd)!r}: {exc}") from exc
    return out.stdout + out.stderr


def compiler_version(cmd: Sequence[str] | None = None) -> str:
    """``--version`` text of the compiler *cmd* (default :func:`find_compiler`)."""
    return _version(tuple(cmd if cmd is not None else find_compiler()))


def cache_dir() -> Path:
    """The build cache: ``$FLMGEN_CACHE`` or ``~/.cache/flmgen``."""
    env = os.environ.get("FLMGEN_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "flmgen"


def _key(cmd: Sequence[str], sources: Sequence[Path], include_dirs: Sequence[Path],
         flags: Sequence[str], kind: str) -> str:
    h = hashlib.sha256()
    h.update(repr((kind, list(cmd), list(flags), sys.platform)).encode())
    h.update(compiler_version(cmd).encode())
    headers: set[Path] = set()
    for d in {s.parent for s in sources} | set(include_dirs):
        headers.update(d.glob("*.h"))
    for path in [*sources, *sorted(headers)]:
        h.update(path.name.encode() + b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:20]


def _build(kind: str, sources: Sequence[str | os.PathLike], name: str,
           flags: Sequence[str], include_dirs: Sequence[str | os.PathLike],
           libs: Sequence[str], directory: str | os.PathLike | None) -> Path:
    srcs = [Path(s).resolve() for s in sources]
    if not srcs:
        raise CompilerError("nothing to compile: no source files given")
    for s in srcs:
        if not s.is_file():
            raise CompilerError(f"C source not found: {s}")
    incs = [Path(d).resolve() for d in include_dirs]
    cmd = find_compiler()
    flags = list(flags)
    key = _key(cmd, srcs, incs, flags, kind)
    out_dir = Path(directory) if directory is not None else cache_dir()
    suffix = _LIB_SUFFIX if kind == "shared" else ""
    target = out_dir / f"{name}-{key}{suffix}"
    if target.exists():
        return target
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{name}-", suffix=".tmp", dir=out_dir)
    os.close(fd)
    tmp = Path(tmp_name)
    link = ["-shared", "-fPIC"] if kind == "shared" else []
    argv = [*cmd, *flags, *link, *(f"-I{d}" for d in incs), "-o", str(tmp),
            *map(str, srcs), *libs]
    try:
        try:
            proc = subprocess.run(argv, capture_output=True, text=True, timeout=600, check=False)
        except OSError as exc:
            raise CompilerError(f"cannot run C compiler {cmd[0]!r}: {exc}") from exc
        if proc.returncode != 0:
            raise CompilerError(
                f"C compilation failed (exit {proc.returncode}): {shlex.join(argv)}\n"
                + (proc.stderr or proc.stdout).strip()
            )
        os.chmod(tmp, 0o755)
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
    return target


def build_shared(sources: Sequence[str | os.PathLike], name: str, *,
                 flags: Sequence[str] = DEFAULT_FLAGS,
                 include_dirs: Sequence[str | os.PathLike] = (),
                 libs: Sequence[str] = ("-lm",),
                 directory: str | os.PathLike | None = None) -> Path:
    """Compile *sources* into a cached shared library and return its path.

    Parameters
    ----------
    sources : sequence of path-like
        C files, compiled and linked together.
    name : str
        Stem of the library file (``NAME-<hash>.so``).
    flags : sequence of str
        Compiler flags (``-shared -fPIC`` are added).
    include_dirs : sequence of path-like
        Extra ``-I`` directories; their ``*.h`` files enter the cache key, as do
        the headers next to each source.
    libs : sequence of str
        Link arguments, placed after the sources.
    directory : path-like, optional
        Cache directory (default :func:`cache_dir`).

    Raises
    ------
    CompilerError
        No compiler, a missing source, or a failed compilation (the message
        contains the compiler's stderr).
    """
    return _build("shared", sources, name, flags, include_dirs, libs, directory)


def build_executable(sources: Sequence[str | os.PathLike], name: str, *,
                     flags: Sequence[str] = DEFAULT_FLAGS,
                     include_dirs: Sequence[str | os.PathLike] = (),
                     libs: Sequence[str] = ("-lm",),
                     directory: str | os.PathLike | None = None) -> Path:
    """Compile and link *sources* into a cached executable; see :func:`build_shared`."""
    return _build("exe", sources, name, flags, include_dirs, libs, directory)
