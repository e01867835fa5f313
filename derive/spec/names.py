"""Model names: the default name of an arm's model, and the rules every model name must follow.

:func:`default_name` is ``flm<N>`` for an arm of one link with N modes (``flm<N>_hub`` with hub-exact
shapes, a ``p`` suffix for a parametric model) and ``arm<n>`` for an arm of n links.

The name prefixes every C symbol and names the generated files (``NAME.py``, ``NAME.c``,
``NAME_sdre.c``, ``NAME_care.c``, ...); ``NAME.py`` is importable as ``NAME``, so the name must not
be that of a module a user of the model imports (:data:`DEPENDENCY_MODULES`).
"""

from __future__ import annotations

import keyword
import re
import sys

from flmgen.derive.spec.arm import ArmSpec
from flmgen.errors import ParameterError

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: longest accepted model name (it prefixes every C symbol and file name)
NAME_MAX = 64
#: The top-level modules of flmgen, of its runtime dependencies, of its optional extras (control, fmu,
#: sweep, test, docs), of everything those install, and of the build tools: what installs them -> distribution ->
#: modules. A model name must not be one of them (the generated NAME.py is importable as NAME and would
#: shadow the module for anyone who imports it from the folder that holds NAME.py). tests/test_derive_inputs.py
#: checks this table against the installed dependency closure; add a new dependency's modules here.
DEPENDENCY_MODULES: dict[str, dict[str, tuple[str, ...]]] = {
    "flmgen itself": {"flmgen": ("flmgen",)},
    "installed with flmgen's runtime dependencies": {
        "sympy": ("sympy", "isympy"), "mpmath": ("mpmath",), "numpy": ("numpy",), "scipy": ("scipy",),
        "jinja2": ("jinja2",), "markupsafe": ("markupsafe",), "click": ("click",), "colorama": ("colorama",),
        "matplotlib": ("matplotlib", "mpl_toolkits", "pylab"), "contourpy": ("contourpy",), "cycler": ("cycler",),
        "fonttools": ("fontTools",), "kiwisolver": ("kiwisolver",), "packaging": ("packaging",),
        "pillow": ("PIL",), "pyparsing": ("pyparsing",), "python-dateutil": ("dateutil",), "six": ("six",),
        "tzdata": ("tzdata",), "threadpoolctl": ("threadpoolctl",),
    },
    "installed with flmgen's control extra": {"control": ("control",)},
    "installed with flmgen's fmu extra": {
        "fmpy": ("fmpy",), "attrs": ("attr", "attrs"), "cmake": ("cmake",), "lark": ("lark",), "lxml": ("lxml",),
        "msgpack": ("msgpack",), "nbformat": ("nbformat",), "fastjsonschema": ("fastjsonschema",),
        "jsonschema": ("jsonschema",), "jsonschema-specifications": ("jsonschema_specifications",),
        "referencing": ("referencing",), "rpds-py": ("rpds",), "jupyter-core": ("jupyter", "jupyter_core"),
        "traitlets": ("traitlets",), "platformdirs": ("platformdirs",), "typing-extensions": ("typing_extensions",),
    },
    "installed with flmgen's sweep extra": {
        "dask": ("dask",), "distributed": ("distributed",), "cloudpickle": ("cloudpickle",), "fsspec": ("fsspec",),
        "partd": ("partd",), "locket": ("locket",), "pyyaml": ("yaml", "_yaml"), "toolz": ("toolz", "tlz"),
        "importlib-metadata": ("importlib_metadata",), "zipp": ("zipp",), "lazy-importer": ("lazy_importer",),
        "psutil": ("psutil",), "sortedcontainers": ("sortedcontainers",), "tblib": ("tblib",),
        "tornado": ("tornado",), "zict": ("zict",),
    },
    "installed with flmgen's test extra": {
        "pytest": ("pytest", "_pytest", "py"), "pluggy": ("pluggy",), "iniconfig": ("iniconfig",),
        "pygments": ("pygments",), "ruff": ("ruff",), "pytest-xdist": ("xdist",), "execnet": ("execnet",),
        "hypothesis": ("hypothesis", "_hypothesis_ftz_detector", "_hypothesis_globals", "_hypothesis_pytestplugin"),
    },
    "installed with flmgen's docs extra": {
        "sphinx": ("sphinx",), "pydata-sphinx-theme": ("pydata_sphinx_theme",), "numpydoc": ("numpydoc",),
        "sphinx-gallery": ("sphinx_gallery",), "sphinx-click": ("sphinx_click",), "myst-parser": ("myst_parser",),
        "accessible-pygments": ("a11y_pygments",), "alabaster": ("alabaster",), "babel": ("babel",),
        "beautifulsoup4": ("bs4",), "certifi": ("certifi",), "charset-normalizer": ("charset_normalizer",),
        "docutils": ("docutils",), "idna": ("idna",), "imagesize": ("imagesize",), "markdown-it-py": ("markdown_it",),
        "mdit-py-plugins": ("mdit_py_plugins",), "mdurl": ("mdurl",), "requests": ("requests",),
        "roman-numerals": ("roman_numerals",),
        "snowballstemmer": ("snowballstemmer",), "soupsieve": ("soupsieve",), "urllib3": ("urllib3",),
        "sphinxcontrib-applehelp": ("sphinxcontrib",), "sphinxcontrib-devhelp": ("sphinxcontrib",),
        "sphinxcontrib-htmlhelp": ("sphinxcontrib",), "sphinxcontrib-jsmath": ("sphinxcontrib",),
        "sphinxcontrib-qthelp": ("sphinxcontrib",), "sphinxcontrib-serializinghtml": ("sphinxcontrib",),
    },
    "one of the build tools": {"setuptools": ("setuptools", "pkg_resources", "_distutils_hack"),
                               "pip": ("pip",), "wheel": ("wheel",), "build": ("build",),
                               "pyproject-hooks": ("pyproject_hooks",)},
}
#: module -> where it comes from ("distribution tornado, installed with flmgen's sweep extra")
_SHADOW_ORIGIN: dict[str, str] = {
    module: why if dist == "flmgen" else f"distribution {dist}, {why}"
    for why, dists in DEPENDENCY_MODULES.items() for dist, modules in dists.items() for module in modules}
#: third-party modules a model name must not shadow (every module of :data:`DEPENDENCY_MODULES`)
SHADOWED = frozenset(_SHADOW_ORIGIN)
#: suffixes of the generated companion files and cached libraries
RESERVED_SUFFIXES = ("_sdre", "_care", "_fastloop")


def default_name(arm: ArmSpec, family: str = "clamped-free", parametric: bool = False) -> str:
    """The default model name of *arm* (modes set): ``flm<N>[_hub|_loaded][p]`` for one link (its family: the
    link's own ``shapes`` or *family*), ``arm<n>`` for n links."""
    if arm.n_links > 1:
        return f"arm{arm.n_links}"
    suffix = {"clamped-free": "", "hub-exact": "_hub", "clamped-loaded": "_loaded"}[arm.link_shapes(family)[0]]
    return f"flm{arm.modes[0]}" + suffix + ("p" if parametric else "")


def validate_name(name: str) -> str:
    """Check a model name; return it unchanged.

    A model name must be a C / Python identifier of at most :data:`NAME_MAX`
    characters (it prefixes the C symbols and names ``NAME.py``). It must not
    be empty, a Python keyword, the name of a standard-library module or of
    a top-level module of flmgen's dependencies, optional extras and build tools
    (:data:`DEPENDENCY_MODULES`; the generated ``NAME.py`` would shadow it for
    anyone who imports it), the stem of a file copied into every model folder
    (``care``, in any letter case: ``care.c`` would be overwritten), or end in
    one of :data:`RESERVED_SUFFIXES` (the companion files ``NAME_sdre.c`` /
    cached ``NAME_fastloop`` libraries of another model).

    Raises
    ------
    ParameterError
        Naming the rule that the name breaks.
    """
    if not isinstance(name, str):
        raise ParameterError(f"model name must be a string, got {name!r}")
    if name == "":
        raise ParameterError("model name (--name) must not be empty")
    if not _NAME.match(name):
        raise ParameterError(f"model name {name!r} must be an identifier ([A-Za-z_][A-Za-z0-9_]*)")
    if len(name) > NAME_MAX:
        raise ParameterError(f"model name {name[:20]!r}... is {len(name)} characters long (at most {NAME_MAX})")
    if keyword.iskeyword(name) or keyword.issoftkeyword(name):
        raise ParameterError(f"model name {name!r} is a Python keyword: NAME.py could not be imported")
    if name in sys.stdlib_module_names or name in SHADOWED:
        origin = "the standard library" if name in sys.stdlib_module_names else _SHADOW_ORIGIN[name]
        raise ParameterError(f"model name {name!r} would shadow the Python module {name!r} ({origin}) "
                             "for anyone importing the generated NAME.py; choose another name")
    if name.lower() == "care":
        raise ParameterError(f"model name {name!r} is reserved: it is the name of the CARE solver whose "
                             f"private copy (NAME_care.c) and identifiers (care_*) every model folder "
                             "carries; choose another name")
    for suffix in RESERVED_SUFFIXES:
        if name.lower().endswith(suffix):
            raise ParameterError(f"model name {name!r} ends in {suffix!r}, reserved for generated companion "
                                 f"files (e.g. NAME{suffix}.c); choose another name")
    return name
