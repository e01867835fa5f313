"""Load and validate the transcription of the paper's printed model.

The data file ``flmgen/paper/printed.toml`` holds every printed number of eq.
(10), the normalised output, the Section 2.2 state equations (with D) and the
Section 5 SDC data (z, H_ij, f_1..f_8, the A/B structure) as *strings*, exactly
as printed. :func:`load_transcription` turns it into an immutable
:class:`Transcription`: numbers with their printed precision, and printed
polynomials that evaluate to :class:`Poly` objects over the state variables
``x1..x6 = [theta, theta_dot, delta1, delta1_dot, delta2, delta2_dot]`` and ``u``
(the hub torque tau).

Printed precision (used by the audit's tolerances): half a unit in the last
printed digit; for an integer, trailing zeros are taken as not significant
(``107500`` is known to +-50, ``76`` to +-0.5), digits after a decimal point
are (``81726.140`` to +-0.0005); a mantissa-exponent number ``71e9`` has the
precision of its mantissa (+-0.5e9).
"""

from __future__ import annotations

import copy
import hashlib
import json
import re
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from importlib import resources
from pathlib import Path
from types import MappingProxyType

from flmgen.errors import ParameterError

#: The polynomial variables: the state x1..x6 of Section 2.2 and the input u.
VARIABLES: tuple[str, ...] = ("x1", "x2", "x3", "x4", "x5", "x6", "u")
#: eq. (10)'s names for the same variables.
EQ10_NAMES: Mapping[str, str] = MappingProxyType(
    {"theta": "x1", "thetadot": "x2", "d1": "x3", "d1dot": "x4", "d2": "x5", "d2dot": "x6", "tau": "u"}
)
_SECTION_NAMES = {
    "eq10": dict(EQ10_NAMES),
    "sec22": {v: v for v in VARIABLES},
    "sec5": {v: v for v in VARIABLES},
}
TABLE1_KEYS = ("length", "width", "height", "youngs_modulus", "second_moment", "hub_inertia", "density")
#: Elements the transcription must hold (group -> element names).
REQUIRED = {
    "eq10.M": ("m11", "m12", "m13", "m21", "m22", "m23", "m31", "m32", "m33"),
    "eq10.Cxdot": ("c1", "c2", "c3"),
    "eq10.K": (),
    "eq10.U": ("u1",),
    "eq10.output": ("y",),
    "sec22.xdot": ("xdot1", "xdot2", "xdot3", "xdot4", "xdot5", "xdot6"),
    "sec22.denominator": ("D",),
    "sec5.z": ("z",),
    "sec5.H": ("H11", "H12", "H13", "H21", "H22", "H23", "H31", "H32", "H33"),
    "sec5.f": ("f1", "f2", "f3", "f4", "f5", "f6", "f7", "f8"),
    "sec5.output": ("Y",),
}
#: Stiffness elements eq. (10) may print (row/column in q = [theta, d1, d2]).
K_ELEMENTS = ("k22", "k23", "k32", "k33")

Monomial = tuple[int, ...]
ONE: Monomial = (0,) * len(VARIABLES)


# --- polynomials -------------------------------------------------------------
class Poly:
    """A sparse polynomial with float coefficients over :data:`VARIABLES`.

    Immutable by convention: every operation returns a new object.
    """

    __slots__ = ("terms",)

    def __init__(self, terms: Mapping[Monomial, float] | None = None):
        self.terms: dict[Monomial, float] = {m: float(c) for m, c in (terms or {}).items() if c != 0.0}

    @classmethod
    def const(cls, value: float) -> Poly:
        """The constant polynomial *value*."""
        return cls({ONE: value})

    @classmethod
    def var(cls, name: str) -> Poly:
        """The polynomial of the single variable *name* (one of :data:`VARIABLES`)."""
        mono = [0] * len(VARIABLES)
        mono[VARIABLES.index(name)] = 1
        return cls({tuple(mono): 1.0})

    def __add__(self, other: Poly | float) -> Poly:
        other = other if isinstance(other, Poly) else Poly.const(other)
        out = dict(self.terms)
        for m, c in other.terms.items():
            out[m] = out.get(m, 0.0) + c
        return Poly(out)

    __radd__ = __add__

    def __neg__(self) -> Poly:
        return Poly({m: -c for m, c in self.terms.items()})

    def __sub__(self, other: Poly | float) -> Poly:
        return self + (-other if isinstance(other, Poly) else -float(other))

    def __mul__(self, other: Poly | float) -> Poly:
        if not isinstance(other, Poly):
            return Poly({m: c * float(other) for m, c in self.terms.items()})
        out: dict[Monomial, float] = {}
        for m1, c1 in self.terms.items():
            for m2, c2 in other.terms.items():
                m = tuple(a + b for a, b in zip(m1, m2))
                out[m] = out.get(m, 0.0) + c1 * c2
        return Poly(out)

    __rmul__ = __mul__

    def diff(self, name: str) -> Poly:
        """Partial derivative with respect to variable *name*."""
        i = VARIABLES.index(name)
        out: dict[Monomial, float] = {}
        for m, c in self.terms.items():
            if m[i]:
                mm = list(m)
                mm[i] -= 1
                out[tuple(mm)] = out.get(tuple(mm), 0.0) + c * m[i]
        return Poly(out)

    def divide_by(self, name: str) -> Poly:
        """Exact division by the variable *name* (every term must contain it)."""
        i = VARIABLES.index(name)
        out = {}
        for m, c in self.terms.items():
            if not m[i]:
                raise ValueError(f"{format_monomial(m)} does not contain {name}")
            mm = list(m)
            mm[i] -= 1
            out[tuple(mm)] = c
        return Poly(out)

    def coeff(self, mono: Monomial) -> float:
        """The coefficient of the monomial *mono* (0.0 if absent)."""
        return self.terms.get(mono, 0.0)

    def monomials(self) -> set[Monomial]:
        """The monomials with a stored coefficient."""
        return set(self.terms)

    def __call__(self, values: Mapping[str, float]) -> float:
        """Evaluate at ``{variable: value}`` (missing variables are 0)."""
        v = [float(values.get(n, 0.0)) for n in VARIABLES]
        total = 0.0
        for m, c in self.terms.items():
            p = c
            for vi, e in zip(v, m):
                if e:
                    p *= vi**e
            total += p
        return total

    def __repr__(self) -> str:
        if not self.terms:
            return "Poly(0)"
        return "Poly(" + " + ".join(f"{c:g}*{format_monomial(m)}" for m, c in sorted(self.terms.items())) + ")"


def parse_monomial(text: str, section: str = "sec22") -> Monomial:
    """``"x3*x2^2"`` (or eq. 10's ``"d1*thetadot^2"``) -> exponent tuple over :data:`VARIABLES`."""
    names = _SECTION_NAMES[section]
    text = text.strip()
    exps = [0] * len(VARIABLES)
    if text == "1":
        return tuple(exps)
    for factor in text.split("*"):
        m = re.fullmatch(r"\s*([A-Za-z][A-Za-z0-9]*)\s*(?:\^\s*(\d+))?\s*", factor)
        if not m or m.group(1) not in names:
            raise ParameterError(f"bad monomial {text!r} (allowed variables: {', '.join(names)})")
        exps[VARIABLES.index(names[m.group(1)])] += int(m.group(2) or 1)
    return tuple(exps)


def format_monomial(mono: Monomial, section: str = "sec22") -> str:
    """Exponent tuple -> ``"x2^2*x3"`` (``"1"`` for the constant); eq. (10)'s names for ``section="eq10"``."""
    names = {v: k for k, v in _SECTION_NAMES[section].items()}
    order = ("x1", "x3", "x5", "x2", "x4", "x6", "u") if section == "eq10" else VARIABLES
    parts = [names[n] if mono[VARIABLES.index(n)] == 1 else f"{names[n]}^{mono[VARIABLES.index(n)]}"
             for n in order if mono[VARIABLES.index(n)]]
    return "*".join(parts) or "1"


def parse_number(text: str) -> tuple[float, float]:
    """A printed number -> ``(value, half_ulp)`` (see the module docstring)."""
    if not isinstance(text, str):
        raise ParameterError(f"printed numbers must be strings (to keep their precision), got {text!r}")
    s = text.strip().lower()
    try:
        d = Decimal(s)
    except InvalidOperation:
        raise ParameterError(f"not a printed number: {text!r}") from None
    mant = s.split("e")[0].lstrip("+-")
    exp = int(s.split("e")[1]) if "e" in s else 0
    if "." in mant:
        last = -len(mant.split(".")[1])
    else:
        digits = mant.lstrip("0") or "0"
        last = len(digits) - len(digits.rstrip("0")) if digits != "0" else 0
    return float(d), 0.5 * 10.0 ** (last + exp)


# --- the transcription --------------------------------------------------------
@dataclass(frozen=True)
class Printed:
    """One printed number: its text, value (float), half a unit in its last digit, citation."""

    key: str
    text: str
    value: float
    half_ulp: float
    cite: str


@dataclass(frozen=True)
class Term:
    """One printed term: the key of its coefficient in :attr:`Transcription.numbers` and its monomial."""
    key: str  # key of the coefficient in Transcription.numbers
    monomial: Monomial


@dataclass(frozen=True)
class Element:
    """A printed polynomial element (possibly a printed alias ``X = Y`` or ``factor*(...)``)."""

    name: str  # "group.element", e.g. "sec5.H.H22"
    cite: str
    terms: tuple[Term, ...] = ()
    factor: str | None = None  # key of a printed prefactor
    over: str | None = None  # name of a printed denominator element (Section 2.2's D)
    alias: str | None = None  # full name of the element this one is printed equal to


@dataclass(frozen=True)
class Transcription:
    """The printed model, immutable. Build with :func:`load_transcription` or :func:`from_mapping`."""

    numbers: Mapping[str, Printed]
    elements: Mapping[str, Element]
    sec5_a: Mapping[str, tuple[tuple[str, str], ...]]
    sec5_b: Mapping[str, str]
    b_divisor: str
    source_hash: str
    source: str = ""
    raw: Mapping = field(default_factory=dict, repr=False, compare=False)

    def value(self, key: str) -> float:
        """The printed number *key* as a float."""
        return self.numbers[key].value

    def element(self, name: str) -> Element:
        """The element *name*, its aliases followed (ParameterError on an alias cycle)."""
        el = self.elements[name]
        seen = {name}
        while el.alias is not None:
            if el.alias in seen:
                raise ParameterError(f"alias cycle at {name}")
            seen.add(el.alias)
            el = self.elements[el.alias]
        return el

    def poly(self, name: str) -> Poly:
        """The printed polynomial *name* (aliases resolved, prefactor applied; not divided by ``over``)."""
        el = self.element(name)
        p = Poly()
        for t in el.terms:
            p = p + Poly({t.monomial: self.numbers[t.key].value})
        if el.factor is not None:
            p = p * self.numbers[el.factor].value
        return p

    def key(self, name: str, monomial: str) -> str:
        """Key of the printed coefficient of *monomial* (in the element's own variables) in element *name*."""
        mono = parse_monomial(monomial, name.split(".")[0])
        for t in self.element(name).terms:
            if t.monomial == mono:
                return t.key
        raise ParameterError(f"{name} prints no {monomial} term")

    def has(self, name: str) -> bool:
        """Whether the transcription has an element *name*."""
        return name in self.elements

    def table1(self) -> dict[str, float]:
        """Table 1 as SI floats (keys as :data:`TABLE1_KEYS`)."""
        return {k: self.value(f"table1.{k}") for k in TABLE1_KEYS}

    def replace(self, key: str, text: str) -> Transcription:
        """A copy with the printed number *key* replaced by *text* (for perturbations and tests)."""
        if key not in self.numbers:
            raise ParameterError(f"no printed number {key!r}")
        old = self.numbers[key]
        value, half = parse_number(text)
        nums = dict(self.numbers)
        nums[key] = Printed(key, text, value, half, old.cite)
        return Transcription(
            MappingProxyType(nums), self.elements, self.sec5_a, self.sec5_b, self.b_divisor,
            source_hash=f"{self.source_hash}+{key}={text}", source=self.source, raw=self.raw,
        )

    def with_value(self, key: str, value: float) -> Transcription:
        """A copy with the number *key* set to *value*, keeping its printed precision."""
        old = self.numbers[key]
        nums = dict(self.numbers)
        nums[key] = Printed(key, repr(value), float(value), old.half_ulp, old.cite)
        return Transcription(
            MappingProxyType(nums), self.elements, self.sec5_a, self.sec5_b, self.b_divisor,
            source_hash=self.source_hash, source=self.source, raw=self.raw,
        )

    def keys_of(self, names: Iterable[str]) -> tuple[str, ...]:
        """Keys of all printed numbers the elements *names* are made of (aliases resolved)."""
        keys: list[str] = []
        for n in names:
            el = self.element(n)
            keys.extend(t.key for t in el.terms)
            if el.factor is not None:
                keys.append(el.factor)
        return tuple(dict.fromkeys(keys))


def _section_of(group: str) -> str:
    return group.split(".")[0]


def _element(group: str, name: str, spec: object, numbers: dict[str, Printed]) -> Element:
    full = f"{group}.{name}"
    if not isinstance(spec, dict) or "cite" not in spec:
        raise ParameterError(f"{full}: expected a table with a 'cite'")
    cite = str(spec["cite"])
    if "alias" in spec:
        return Element(full, cite, alias=f"{group}.{spec['alias']}")
    terms = []
    seen: set[Monomial] = set()
    for item in spec.get("terms", []):
        if not (isinstance(item, list) and len(item) == 2):
            raise ParameterError(f"{full}: each term must be [coefficient, monomial], got {item!r}")
        coef, mono_text = item
        mono = parse_monomial(str(mono_text), _section_of(group))
        if mono in seen:
            raise ParameterError(f"{full}: monomial {mono_text!r} appears twice")
        seen.add(mono)
        key = f"{full}[{mono_text}]"
        value, half = parse_number(coef)
        numbers[key] = Printed(key, coef, value, half, f"{cite}, coefficient of {mono_text}")
        terms.append(Term(key, mono))
    factor = None
    if "factor" in spec:
        factor = f"{full}[factor]"
        value, half = parse_number(spec["factor"])
        numbers[factor] = Printed(factor, spec["factor"], value, half, f"{cite}, prefactor")
    over = f"sec22.denominator.{spec['over']}" if "over" in spec else None
    return Element(full, cite, tuple(terms), factor, over)


def from_mapping(data: Mapping, source_hash: str | None = None) -> Transcription:
    """Validate a parsed transcription (the TOML's structure) and build a :class:`Transcription`.

    Raises
    ------
    ParameterError
        Missing sections/elements, numbers not given as strings, bad monomials,
        dangling aliases or A/B references.
    """
    if data.get("schema") != 1:
        raise ParameterError(f"transcription schema must be 1, got {data.get('schema')!r}")
    numbers: dict[str, Printed] = {}
    elements: dict[str, Element] = {}
    t1 = data.get("table1", {})
    for k in TABLE1_KEYS:
        if k not in t1 or "value" not in t1[k]:
            raise ParameterError(f"transcription lacks table1.{k}")
        value, half = parse_number(t1[k]["value"])
        numbers[f"table1.{k}"] = Printed(f"table1.{k}", t1[k]["value"], value, half, t1[k].get("cite", "Table 1"))
    for group, names in REQUIRED.items():
        sec, sub = group.split(".")
        table = data.get(sec, {}).get(sub)
        if not isinstance(table, dict):
            raise ParameterError(f"transcription lacks [{group}]")
        for name in names:
            if name not in table:
                raise ParameterError(f"transcription lacks {group}.{name}")
        for name, spec in table.items():
            if group == "eq10.K" and name not in K_ELEMENTS:
                raise ParameterError(f"eq10.K.{name}: stiffness elements are {', '.join(K_ELEMENTS)}")
            elements[f"{group}.{name}"] = _element(group, name, spec, numbers)
    for el in elements.values():
        if el.alias is not None and el.alias not in elements:
            raise ParameterError(f"{el.name}: alias of unknown element {el.alias}")
        if el.over is not None and el.over not in elements:
            raise ParameterError(f"{el.name}: denominator {el.over} is not transcribed")
    sec5 = data.get("sec5", {})
    a_spec = sec5.get("A", {})
    b_spec = sec5.get("B", {})
    sec5_a: dict[str, tuple[tuple[str, str], ...]] = {}
    for name, pairs in a_spec.items():
        if not re.fullmatch(r"A[246][1-6]", name):
            raise ParameterError(f"sec5.A.{name}: expected A<row><col> with row in 2, 4, 6")
        checked = []
        for pair in pairs:
            h, f = pair
            if f"sec5.H.{h}" not in elements or f"sec5.f.{f}" not in elements:
                raise ParameterError(f"sec5.A.{name}: unknown {h} or {f}")
            checked.append((h, f))
        sec5_a[name] = tuple(checked)
    sec5_b = {}
    for name, h in b_spec.items():
        if name not in ("B2", "B4", "B6") or f"sec5.H.{h}" not in elements:
            raise ParameterError(f"sec5.B.{name} = {h!r} is not a B element over a transcribed H")
        sec5_b[name] = h
    if not sec5_a or not sec5_b:
        raise ParameterError("transcription lacks the Section 5 A/B structure")
    if source_hash is None:
        source_hash = hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()
    return Transcription(
        MappingProxyType(numbers), MappingProxyType(elements), MappingProxyType(sec5_a),
        MappingProxyType(sec5_b), str(sec5.get("b_divisor", "z")), source_hash,
        source=str(data.get("source", "")), raw=MappingProxyType(dict(data)),
    )


def default_path() -> Path:
    """Path of the packaged transcription ``printed.toml``."""
    return Path(str(resources.files("flmgen.paper").joinpath("printed.toml")))


def file_hash(path: str | Path | None = None) -> str:
    """SHA-256 (hex) of the transcription file's bytes (the ``paper`` preset's SOURCE_HASH)."""
    return hashlib.sha256(Path(path or default_path()).read_bytes()).hexdigest()


def apply_corrections(data: Mapping) -> dict:
    """A copy of a parsed transcription with its ``[[corrections]]`` applied (and removed).

    Each correction names a ``target`` element (``"group.sub.name"``, or
    ``"sec5.b_divisor"``) and one operation: ``value`` (replace the coefficient
    of ``monomial``; ``monomial = "factor"`` replaces the prefactor),
    ``new_monomial``, ``add = [coef, monomial]`` or ``remove = true``.

    Raises
    ------
    ParameterError
        A correction addresses an element or term that is not transcribed.
    """
    out = copy.deepcopy(dict(data))
    for c in out.pop("corrections", []):
        target = str(c.get("target", ""))
        if target == "sec5.b_divisor":
            out["sec5"]["b_divisor"] = c["value"]
            continue
        try:
            sec, grp, name = target.split(".")
            table = out[sec][grp]
        except (ValueError, KeyError):
            raise ParameterError(f"correction targets unknown element {target!r}") from None
        if "add" in c:
            el = table.setdefault(name, {"cite": f"{target} (added by a correction: {c.get('why', '')})", "terms": []})
            el.setdefault("terms", []).append(list(c["add"]))
            continue
        if name not in table:
            raise ParameterError(f"correction targets unknown element {target!r}")
        el = table[name]
        mono = str(c.get("monomial", ""))
        if mono == "factor":
            el["factor"] = c["value"]
            continue
        want = parse_monomial(mono, sec)
        idx = next((i for i, t in enumerate(el.get("terms", [])) if parse_monomial(t[1], sec) == want), None)
        if idx is None:
            raise ParameterError(f"correction: {target} prints no {mono} term")
        if c.get("remove"):
            del el["terms"][idx]
        elif "value" in c:
            el["terms"][idx][0] = c["value"]
        elif "new_monomial" in c:
            el["terms"][idx][1] = c["new_monomial"]
        else:
            raise ParameterError(f"correction of {target} has no operation")
    return out


def load_transcription(path: str | Path | None = None, corrected: bool = False) -> Transcription:
    """Load and validate a transcription file (default: the packaged ``printed.toml``).

    Parameters
    ----------
    path : path-like, optional
    corrected : bool
        Apply the file's ``[[corrections]]`` (:func:`apply_corrections`); the
        source hash then gets a ``+corrections`` suffix.

    Raises
    ------
    ParameterError
        The file is missing, not TOML, or fails validation (see :func:`from_mapping`).
    """
    p = Path(path) if path is not None else default_path()
    try:
        raw = p.read_bytes()
        data = tomllib.loads(raw.decode("utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ParameterError(f"cannot read transcription {p}: {exc}") from exc
    digest = hashlib.sha256(raw).hexdigest()
    if corrected:
        return from_mapping(apply_corrections(data), source_hash=digest + "+corrections")
    return from_mapping(data, source_hash=digest)
