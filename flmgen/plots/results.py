"""Reading a ``flmgen simulate`` results folder: one case's CSV and ``metrics.json``.

The folder holds ``<case>.csv`` (one per case of :data:`CASES`) with header
``t,<torques>,<state names>[,<state>_hat...]``, the torque columns ``u`` for one input and
``u1,...,uNU`` for several (:attr:`flmgen.model.layout.Layout.torque_columns`), and ``metrics.json``.
:func:`load_results` reads one case into a :class:`Results`; :func:`read_case_csv` refuses a damaged
CSV naming the file, the line and what is wrong.

Incomplete runs
    A case marked ``"incomplete": true`` in ``metrics.json`` (a run stopped
    early, with a ``stopped`` entry giving the time and reason) holds only the
    rows up to the stop (:attr:`Results.incomplete`, :attr:`Results.stop`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flmgen.errors import ParameterError

CASES = ("sdre", "kf-hub", "kf-full")


@dataclass(frozen=True)
class Results:
    """One case of a ``flmgen simulate`` folder.

    Attributes
    ----------
    folder : Path
    case : str
    t : ndarray, (K,)
        Time (s), increasing.
    u : ndarray, (K, NU)
        The joint torques (N m), one column per input.
    x : ndarray, (K, n_states)
        True state, columns in ``state_names`` order.
    state_names : tuple of str
    metrics : dict
        The parsed ``metrics.json``.
    """

    folder: Path
    case: str
    t: np.ndarray
    u: np.ndarray
    x: np.ndarray
    state_names: tuple
    metrics: dict

    input_names: tuple = ("u",)

    @property
    def joint_references(self) -> tuple[float, ...] | None:
        """The reference angle of every joint (rad), from ``metrics.json``; a scalar reference is ``(ref,)``."""
        ref = self.metrics.get("scenario", {}).get("reference")
        if ref is None:
            return None
        try:
            return tuple(float(r) for r in (ref if isinstance(ref, (list, tuple)) else (ref,)))
        except (TypeError, ValueError):
            return None

    @property
    def incomplete(self) -> bool:
        """Whether ``metrics.json`` marks this case incomplete (the run stopped early)."""
        return bool(_case_entry(self.metrics, self.case).get("incomplete"))

    @property
    def stop(self) -> str:
        """How the run stopped, from the case's ``stopped`` entry: ``"it stopped at t = 0.42 s (reason)"``."""
        return _stop_text(_case_entry(self.metrics, self.case))


def _case_entry(metrics: dict, case: str) -> dict:
    cases = metrics.get("cases")
    entry = cases.get(case) if isinstance(cases, dict) else None
    return entry if isinstance(entry, dict) else {}


def finite_number(v) -> float | None:
    """*v* as a float if it is a finite int or float (not a bool), else None."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def _stop_text(entry: dict) -> str:
    """``"it stopped at t = T s (REASON)"`` from a case's ``stopped`` entry (a dict, a time or a reason)."""
    stopped = entry.get("stopped")
    t, reason = None, None
    if isinstance(stopped, dict):
        t = next((finite_number(stopped[k]) for k in ("t", "t_s", "time", "time_s")
                  if finite_number(stopped.get(k)) is not None), None)
        reason = next((stopped[k] for k in ("reason", "message", "error") if isinstance(stopped.get(k), str)), None)
    elif finite_number(stopped) is not None:
        t = finite_number(stopped)
    elif isinstance(stopped, str):
        reason = stopped
    return ("it stopped" + (f" at t = {t:g} s" if t is not None else "")
            + (f" ({reason.strip()})" if reason and reason.strip() else ""))


def load_results(folder: str | os.PathLike, case: str = "sdre") -> Results:
    """Read ``<case>.csv`` (:func:`read_case_csv`) and ``metrics.json`` from a ``flmgen simulate`` folder.

    Raises
    ------
    ParameterError
        Missing folder, files or columns, unknown case, unreadable or damaged
        CSV (naming the file and line), fewer than two rows.
    """
    folder = Path(folder)
    if case not in CASES:
        raise ParameterError(f"unknown case {case!r}; use one of {', '.join(CASES)}")
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise ParameterError(f"results folder {folder} {what} (write one with `flmgen simulate --out`)")
    mpath = folder / "metrics.json"
    if not mpath.is_file():
        raise ParameterError(f"{folder} has no metrics.json: not a `flmgen simulate` results folder")
    try:
        metrics = json.loads(mpath.read_text())
    except (OSError, ValueError) as exc:
        raise ParameterError(f"cannot read {mpath}: {exc}") from exc
    if not isinstance(metrics, dict) or not isinstance(metrics.get("model"), dict):
        raise ParameterError(f"{mpath} has no 'model' entry: not a `flmgen simulate` results folder")
    cpath = folder / f"{case}.csv"
    if not cpath.is_file():
        have = sorted(c for c in CASES if (folder / f"{c}.csv").is_file())
        raise ParameterError(
            f"{folder} has no {case}.csv (the run did not include case {case!r}); "
            + (f"available: {', '.join(have)}" if have else "it holds no case CSV at all")
        )
    header, data, lines = read_case_csv(cpath)
    if data.shape[0] < 2:
        entry = _case_entry(metrics, case)
        why = f" (the run is incomplete: {_stop_text(entry)})" if entry.get("incomplete") else ""
        raise ParameterError(f"{cpath} has {data.shape[0]} data row: at least 2 are needed to animate{why}")
    t = data[:, 0]
    steps = np.flatnonzero(~(np.diff(t) > 0))
    if steps.size:
        k = int(steps[0])
        raise ParameterError(f"{cpath}, line {lines[k + 1]}: time {t[k + 1]:g} s does not come after "
                             f"{t[k]:g} s on line {lines[k]} (the time column must increase)")
    n_u = _input_columns(header)
    names = tuple(h for h in header[1 + n_u:] if not h.endswith("_hat"))
    cols = [header.index(n) for n in names]
    u = data[:, 1:1 + n_u]
    return Results(folder=folder, case=case, t=t, u=u, x=data[:, cols], state_names=names, metrics=metrics,
                   input_names=tuple(header[1:1 + n_u]))


def _input_columns(header: list) -> int:
    """How many input columns follow ``t``: 1 for ``u``, NU for ``u1..uNU``, 0 for neither (the columns of
    :attr:`flmgen.model.layout.Layout.torque_columns`)."""
    if header[1:2] == ["u"]:
        return 1
    n = 0
    while 1 + n < len(header) and header[1 + n] == f"u{n + 1}":
        n += 1
    return n


def _check_header(path: Path, header: list[str]) -> None:
    """The header of a case CSV: ``t``, the input columns, at least one state, ``<state>_hat`` estimates."""
    if header[0] != "t":
        raise ParameterError(f"{path}: column 1 of the header must be 't' (time, s), got {header[0]!r}; "
                             "not a `flmgen simulate` case CSV")
    for j, h in enumerate(header):
        if not h:
            raise ParameterError(f"{path}: the header has an empty column name (column {j + 1})")
        if header.index(h) != j:
            raise ParameterError(f"{path}: the header names column {h!r} twice (columns {header.index(h) + 1} "
                                 f"and {j + 1})")
    n_u = _input_columns(header)
    if n_u == 0:
        got = f"got {header[1]!r}" if len(header) > 1 else "it has no second column"
        raise ParameterError(f"{path}: the header has no input column after 't' (expected 'u', or 'u1,...,uNU' "
                             f"for several inputs), {got}")
    rest = header[1 + n_u:]
    states = [h for h in rest if not h.endswith("_hat")]
    if not states:
        raise ParameterError(f"{path}: the header has no state columns after the input column(s) "
                             f"{','.join(header[1:1 + n_u])}")
    for h in rest:
        if h.endswith("_hat") and h[:-4] not in states:
            raise ParameterError(f"{path}: header column {h!r} is the estimate of a state the header does not "
                                 f"name ({h[:-4]!r})")


def read_case_csv(path: str | os.PathLike) -> tuple[list[str], np.ndarray, list[int]]:
    """Read a case CSV of ``flmgen simulate``: its header, its rows, and the line number of each row.

    Blank lines are skipped. A damaged file is refused naming the file, the
    line and what is wrong: empty, not text, a bad header (:func:`_check_header`),
    no data rows, a last row without its newline (truncated: ``flmgen
    simulate`` ends every row with one, so the file was cut off, perhaps inside
    a number), a row with another column count than the header, a value that
    is not a number, or a non-finite value.

    Returns
    -------
    header : list of str
    data : ndarray, (K, len(header))
    lines : list of int, (K,)
        The 1-based line number of each row in the file.

    Raises
    ------
    ParameterError
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ParameterError(f"cannot read {path}: {exc.strerror or exc}") from exc
    if not raw.strip():
        raise ParameterError(f"{path} is empty: no header and no rows (was the run interrupted before it wrote "
                             "them?); run `flmgen simulate` again")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ParameterError(f"{path} is not a text CSV: line {line} holds bytes that are not text") from exc
    if "\0" in text:
        line = text[:text.index("\0")].count("\n") + 1
        raise ParameterError(f"{path} is not a text CSV: line {line} holds a NUL byte")
    complete = text.endswith("\n")
    rows = text.split("\n")
    if complete:
        rows.pop()
    rows = [r[:-1] if r.endswith("\r") else r for r in rows]
    header = [h.strip() for h in rows[0].split(",")]
    _check_header(path, header)
    numbered = [(i, r) for i, r in enumerate(rows[1:], start=2) if r.strip()]
    if not numbered:
        raise ParameterError(f"{path} has a header but no data rows (the run wrote none)")
    n = len(header)
    if not complete:  # flmgen ends every row with a newline: the last one was cut off, maybe inside a number
        i, row = numbered[-1]
        raise ParameterError(f"{path}, line {i}: truncated row ({len(row.split(','))} of {n} columns, no newline "
                             f"at its end); {_CUT}")
    try:
        data = np.loadtxt([r for _, r in numbered], delimiter=",", ndmin=2, dtype=float, comments=None)
    except ValueError:
        data = None
    if data is None or data.shape[1] != n:
        _diagnose(path, header, numbered)
    bad = np.flatnonzero(~np.all(np.isfinite(data), axis=1))
    if bad.size:
        k = int(bad[0])
        j = int(np.flatnonzero(~np.isfinite(data[k]))[0])
        raise ParameterError(f"{path}, line {numbered[k][0]}: non-finite value {data[k, j]:g} in column "
                             f"{header[j]} (a diverged run?)")
    return header, data, [i for i, _ in numbered]


_CUT = ("the file ends in the middle of it: it was cut off, e.g. by an interrupted copy, a full disk or a killed "
        "run; run `flmgen simulate` again")


def _diagnose(path: Path, header: list[str], numbered: list[tuple[int, str]]) -> None:
    """Raise the error of the first row NumPy could not read (see :func:`read_case_csv`)."""
    n = len(header)
    for i, row in numbered:
        fields = row.split(",")
        if len(fields) != n:
            raise ParameterError(f"{path}, line {i}: {len(fields)} columns where the header names {n} "
                                 f"({','.join(header)})")
        for j, value in enumerate(fields):
            try:
                float(value)
            except ValueError:
                raise ParameterError(f"{path}, line {i}, column {j + 1} ({header[j]}): {value.strip()!r} is not "
                                     "a number") from None
    raise ParameterError(f"{path}: the rows cannot be read as numbers")
