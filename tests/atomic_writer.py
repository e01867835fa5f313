"""Subprocess helper for tests/test_reliability_output.py (not a test module).

Usage: ``python atomic_writer.py DEST VERSION [--no-exchange] [--hold SECONDS] [--barrier DIR]``

Writes, through :func:`flmgen.atomic.atomic_folder`, a folder DEST holding
``a.txt``, ``b.txt`` and ``sub/c.txt``, each containing VERSION: a "complete
version" is exactly that set with one VERSION everywhere (plus the marker).
``--no-exchange`` disables renameat2 so the two-rename fallback runs;
``--hold`` sleeps inside the write; ``--barrier DIR`` creates ``DIR/ready-VERSION``
inside the write and waits for ``DIR/go`` (so concurrent writers swap at once).
Faults are injected by the caller with ``FLMGEN_FAULT_INJECT``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from flmgen import atomic

FILES = ("a.txt", "b.txt", "sub/c.txt")


def main(argv: list[str]) -> None:
    dest, version = argv[0], argv[1]
    if "--no-exchange" in argv:
        atomic._exchange = lambda a, b: False
    hold = float(argv[argv.index("--hold") + 1]) if "--hold" in argv else 0.0
    barrier = Path(argv[argv.index("--barrier") + 1]) if "--barrier" in argv else None
    with atomic.atomic_folder(dest, "test writer") as tmp:
        (tmp / "sub").mkdir()
        for i, name in enumerate(FILES):
            (tmp / name).write_text(version)
            if i == 0 and hold:
                time.sleep(hold)
        if barrier is not None:
            (barrier / f"ready-{version}").touch()
            while not (barrier / "go").exists():
                time.sleep(0.0005)


if __name__ == "__main__":
    main(sys.argv[1:])
