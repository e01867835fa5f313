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

import atexit
import ctypes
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
STRICT_FLAGS: tuple[str, ...] = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic")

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


#: leading bytes of the object formats a compiler may write (ELF, Mach-O 32/64/fat, PE)
_MAGIC: tuple[bytes, ...] = (b"\x7fELF", b"\xfe\xed\xfa\xce", b"\xce\xfa\xed\xfe", b"\xfe\xed\xfa\xcf",
                             b"\xcf\xfa\xed\xfe", b"\xca\xfe\xba\xbe", b"MZ")

_private_cache: Path | None = None


def _private_cache_dir(reason: str) -> Path:
    """A per-process temporary build cache, used when the configured one is not writable.

    Created (with one notice on stderr) on first use and removed at exit.
    """
    global _private_cache
    if _private_cache is None:
        _private_cache = Path(tempfile.mkdtemp(prefix="flmgen-cache-"))
        atexit.register(shutil.rmtree, _private_cache, ignore_errors=True)
        print(f"notice: build cache {cache_dir()} is not writable ({reason}); "
              f"using a private temporary cache {_private_cache} for this process "
              "(set FLMGEN_CACHE to a writable folder to keep builds)", file=sys.stderr)
    return _private_cache


def _writable(out_dir: Path) -> str | None:
    """None if *out_dir* exists (created if needed) and accepts a new file, else the reason."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".probe-", dir=out_dir)
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(fd)
    os.unlink(probe)
    return None


def _dlclose(lib: ctypes.CDLL) -> None:
    """Unload a library opened only to check it (so a later load of a rebuilt file is fresh)."""
    import _ctypes

    try:
        if sys.platform == "win32":
            _ctypes.FreeLibrary(lib._handle)
        else:
            _ctypes.dlclose(lib._handle)
    except (AttributeError, OSError):  # pragma: no cover - unloading is best effort
        pass


def verify_output(path: Path, kind: str, symbols: Sequence[str] = ()) -> str | None:
    """Why the built file *path* is unusable, or None when it is fine.

    The file must exist, be non-empty and start like an object file; a shared
    library must load with :mod:`ctypes` and export every name in *symbols*.
    """
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError as exc:
        return f"cannot read {path.name}: {exc.strerror or exc}"
    if size == 0:
        return f"{path.name} is empty"
    if not any(head.startswith(m) for m in _MAGIC):
        return f"{path.name} is not an executable or library file (starts with {head!r})"
    if kind != "shared":
        return None
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        return f"{path.name} does not load: {exc}"
    try:
        missing = [s for s in symbols if not hasattr(lib, s)]
    finally:
        _dlclose(lib)
    if missing:
        return f"{path.name} lacks the symbol(s) {', '.join(missing)}"
    return None


def _compile(argv: list[str], cmd: list[str], tmp: Path, kind: str, symbols: Sequence[str]) -> None:
    try:
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=600, check=False)
    except OSError as exc:
        raise CompilerError(f"cannot run C compiler {cmd[0]!r}: {exc}") from exc
    except subprocess.TimeoutExpired as exc:
        raise CompilerError(f"C compiler {cmd[0]!r} did not finish within {exc.timeout:g} s: {shlex.join(argv)}") from exc
    output = ((proc.stderr or "") + (proc.stdout or "")).strip()
    if proc.returncode != 0:
        raise CompilerError(
            f"C compilation failed (exit {proc.returncode}): {shlex.join(argv)}\n" + output
        )
    problem = verify_output(tmp, kind, symbols)
    if problem is not None:
        raise CompilerError(
            f"C compiler {cmd[0]!r} exited 0 but its output is unusable ({problem}): {shlex.join(argv)}"
            + (f"\ncompiler output:\n{output}" if output else "\n(the compiler printed nothing)")
        )


def _build(kind: str, sources: Sequence[str | os.PathLike], name: str,
           flags: Sequence[str], include_dirs: Sequence[str | os.PathLike],
           libs: Sequence[str], directory: str | os.PathLike | None,
           symbols: Sequence[str] = ()) -> Path:
    srcs = [Path(s).resolve() for s in sources]
    if not srcs:
        raise CompilerError("nothing to compile: no source files given")
    for s in srcs:
        if not s.is_file():
            raise CompilerError(f"C source not found: {s}")
    incs = [Path(d).resolve() for d in include_dirs]
    cmd = find_compiler()
    flags = list(flags)
    symbols = tuple(symbols)
    key = _key(cmd, srcs, incs, flags, kind)
    out_dir = Path(directory) if directory is not None else cache_dir()
    suffix = _LIB_SUFFIX if kind == "shared" else ""
    target = out_dir / f"{name}-{key}{suffix}"
    if target.exists():
        if verify_output(target, kind, symbols) is None:
            return target
        # A truncated or damaged cache entry: build it again (once) in its place.
    reason = _writable(out_dir)
    if reason is not None:
        if directory is not None:
            raise CompilerError(f"cannot write to the build folder {out_dir}: {reason}")
        out_dir = _private_cache_dir(reason)
        target = out_dir / target.name
        if target.exists() and verify_output(target, kind, symbols) is None:
            return target
    fd, tmp_name = tempfile.mkstemp(prefix=f".{name}-", suffix=".tmp", dir=out_dir)
    os.close(fd)
    tmp = Path(tmp_name)
    link = ["-shared", "-fPIC"] if kind == "shared" else []
    argv = [*cmd, *flags, *link, *(f"-I{d}" for d in incs), "-o", str(tmp),
            *map(str, srcs), *libs]
    try:
        _compile(argv, cmd, tmp, kind, symbols)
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
                 directory: str | os.PathLike | None = None,
                 symbols: Sequence[str] = ()) -> Path:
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
        Cache directory (default :func:`cache_dir`; if that is not writable, a
        private temporary cache for this process, with a notice on stderr).
    symbols : sequence of str
        Names the library must export. A new build, and a cached one before
        it is returned, must load with :mod:`ctypes` and have them; a cached
        library that does not (truncated, damaged) is built again.

    Raises
    ------
    CompilerError
        No compiler, a missing source, a failed compilation (the message
        contains the compiler's stderr), a compiler that exits 0 but writes no
        usable library (the message contains its output), or an explicit
        *directory* that cannot be written.
    """
    return _build("shared", sources, name, flags, include_dirs, libs, directory, symbols)


def build_executable(sources: Sequence[str | os.PathLike], name: str, *,
                     flags: Sequence[str] = DEFAULT_FLAGS,
                     include_dirs: Sequence[str | os.PathLike] = (),
                     libs: Sequence[str] = ("-lm",),
                     directory: str | os.PathLike | None = None) -> Path:
    """Compile and link *sources* into a cached executable; see :func:`build_shared`."""
    return _build("exe", sources, name, flags, include_dirs, libs, directory)
