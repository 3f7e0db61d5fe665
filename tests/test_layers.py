"""The layers of DEVELOPERS.md, read off the source: no import runs up a layer, and no module
imports another package's private module.

Every ``import`` and ``from ... import`` in ``vamos_sim/`` (at module level, in functions, under
``TYPE_CHECKING``; relative ones resolved) is checked against two rules:

- **Layers**, bottom to top: the utilities (``vamos_sim/{errors,logs,outputs,shards,...}.py``
  and ``vamos_sim/executors``: they import no layer), ``terrain``, ``robots`` (which may import
  ``terrain``), ``sim``, ``data``, ``locomotion``, ``affordance``, ``planner``, ``nav``, ``viz``,
  and on top the command line (``cli.py``, ``demo.py`` and the dispatcher's own modules). A
  module imports its own layer and the layers below it; a package's command modules
  (``_cli*.py``) belong to their package's layer.
- **Privacy**: a module whose name starts with ``_`` (``vamos_sim/sim/_native.py``) is private to
  its package: only modules inside that package import it (or names from it); other packages go
  through its public modules. ``vamos_sim/_*.py`` are private to the distribution, shared by
  every layer.

And the library logs, the command line prints: ``print`` and ``sys.stdout/stderr.write`` stand
only in the command line's modules (the top layer and every package's ``_cli*.py``).

The checkers themselves are tested on hand-written modules, so that a bad import is seen to fail.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import vamos_sim

ROOT = Path(vamos_sim.__file__).resolve().parent

UTILITIES = frozenset(
    {
        "errors",
        "logs",
        "outputs",
        "code_identity",
        "executors",
        "shards",
        "_resources",
        "_urls",
        "_lock",
        "_changes",
        "_closing",
        "_cli_types",
    }
)
"""Top-level modules (and the ``executors`` package) every layer may import; they import only
each other."""

LAYERS = ("terrain", "robots", "sim", "data", "locomotion", "affordance", "planner", "nav", "viz")
"""The packages, bottom to top."""

TOP = frozenset({"cli", "demo", "_cli_errors", "_cli_help"})
"""The command line: the dispatcher, its error boundary and help, and the demo pipeline."""


def layer(module: str) -> int:
    """Rank of ``module`` (``vamos_sim.x.y``): 0 for the utilities, 1 .. 9 for ``LAYERS``, 10 for
    the command line. A module in none of them fails the test: place it in DEVELOPERS.md and
    here."""
    parts = module.split(".")
    if parts[0] != "vamos_sim":
        raise ValueError(f"{module} is not a module of vamos_sim")
    if len(parts) == 1 or parts[1] in UTILITIES or parts[1].startswith("__"):
        return 0  # vamos_sim itself holds only __version__
    if parts[1] in LAYERS:
        return 1 + LAYERS.index(parts[1])
    if parts[1] in TOP:
        return 1 + len(LAYERS)
    raise AssertionError(
        f"vamos_sim/{parts[1]} is in no layer: add it to DEVELOPERS.md's layout and to "
        "tests/test_layers.py (UTILITIES, LAYERS or TOP)"
    )


def module_name(path: Path, root: Path = ROOT) -> str:
    """``vamos_sim/sim/engine.py`` -> ``vamos_sim.sim.engine`` (a package: its ``__init__``'s
    dotted name, ``vamos_sim.sim``)."""
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported(module: str, tree: ast.Module, *, is_package: bool) -> list[tuple[int, str]]:
    """(line, dotted target) of every vamos_sim import in ``tree``: ``import a.b`` gives
    ``a.b``, ``from a.b import c`` gives ``a.b.c`` (a submodule or a name of ``a.b``)."""
    package = module if is_package else module.rpartition(".")[0]
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*up, *([base] if base else [])])
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names]
    return [(line, t) for line, t in out if t.split(".")[0] == "vamos_sim"]


def is_module(dotted: str, root: Path = ROOT) -> bool:
    """Whether ``vamos_sim.a.b`` is a module or package of the source tree (else a name)."""
    path = root.parent.joinpath(*dotted.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def private_owner(target: str) -> str | None:
    """The package a private target belongs to; None for a public one. The first ``_`` name on
    the path decides (a dunder such as ``__version__`` is public): a private module belongs to
    the package that holds it (``vamos_sim.sim._native.NativeBackend`` -> ``vamos_sim.sim``), a
    private name of a module to that module's package (``vamos_sim.nav.runner._put_back`` ->
    ``vamos_sim.nav``)."""
    parts = target.split(".")
    for i, p in enumerate(parts[1:], start=1):
        if p.startswith("_") and not p.startswith("__"):
            cut = i if is_module(".".join(parts[: i + 1])) else i - 1
            return ".".join(parts[: max(cut, 1)])
    return None


def violations(module: str, source: str, *, is_package: bool = False) -> list[str]:
    """What ``module`` (its ``source``) does against the two rules, one line each."""
    found = []
    own = layer(module)
    for line, target in imported(module, ast.parse(source), is_package=is_package):
        if layer(target) > own:
            found.append(
                f"{module}:{line} imports {target}, a layer above it "
                f"({target.split('.')[1]} over {module.split('.')[1]})"
            )
        owner = private_owner(target)
        if owner is not None and not (module == owner or module.startswith(owner + ".")):
            found.append(
                f"{module}:{line} imports {target}, private to {owner}: use a public module of "
                f"{owner} (or make the part it needs public there)"
            )
    return found


def is_command_line(module: str) -> bool:
    """Whether ``module`` is one of the command line's, which print: the top layer and every
    package's command modules (``_cli*.py``)."""
    return layer(module) == 1 + len(LAYERS) or module.rpartition(".")[2].startswith("_cli")


def prints(module: str, source: str) -> list[str]:
    """Where a library module (not the command line's) prints, one line each."""
    if is_command_line(module):
        return []
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Name) and f.id == "print":
            found.append(f"{module}:{node.lineno} prints: log instead (the command line prints)")
        elif (
            isinstance(f, ast.Attribute)
            and f.attr in ("write", "writelines")
            and isinstance(f.value, ast.Attribute)
            and f.value.attr in ("stdout", "stderr")
        ):
            found.append(f"{module}:{node.lineno} writes to sys.{f.value.attr}: log instead")
    return found


def test_no_import_runs_up_a_layer_or_into_another_package_s_private_module() -> None:
    found = []
    files = sorted(ROOT.rglob("*.py"))
    assert len(files) > 50, f"only {len(files)} source files under {ROOT}"
    for path in files:
        found += violations(
            module_name(path), path.read_text(encoding="utf-8"), is_package=path.stem == "__init__"
        )
    assert not found, "\n".join(found)


def test_the_library_logs_and_the_command_line_prints() -> None:
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        found += prints(module_name(path), path.read_text(encoding="utf-8"))
    assert not found, "\n".join(found)


def test_every_top_level_module_and_package_has_a_layer() -> None:
    names = [p.stem for p in ROOT.glob("*.py")] + [
        p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()
    ]
    for name in names:
        layer(f"vamos_sim.{name}")  # raises for one in no layer


# --- the checker on hand-written modules -------------------------------------------------------


@pytest.mark.parametrize(
    ("module", "source"),
    [
        ("vamos_sim.terrain._mesh", "from vamos_sim.robots import get_robot\n"),
        ("vamos_sim.sim.scene", "def f():\n    from vamos_sim.data import labels\n"),
        ("vamos_sim.data.rows", "from ..planner import render\n"),
        ("vamos_sim.errors", "import vamos_sim.terrain\n"),
        ("vamos_sim.viz.figures", "from vamos_sim import cli\n"),
        ("vamos_sim.locomotion.env", "from vamos_sim.sim._native import NativeBackend\n"),
        ("vamos_sim.demo", "from vamos_sim.terrain import _sets\n"),
        ("vamos_sim.nav.bench", "import vamos_sim.data.rollouts._x\n"),
        ("vamos_sim.viz._cli", "from vamos_sim.nav.runner import _put_back\n"),
    ],
)
def test_the_checker_refuses_a_bad_import(module: str, source: str) -> None:
    assert violations(module, source)


@pytest.mark.parametrize(
    ("module", "source"),
    [
        ("vamos_sim.robots.gait", "from vamos_sim.terrain import Terrain\n"),
        ("vamos_sim.sim.engine", "from vamos_sim.sim._native import NativeBackend\n"),
        ("vamos_sim.sim", "from ._native import NativeBackend\nfrom . import engine\n"),
        ("vamos_sim.nav.runner", "from .statemachine import _helper\n"),
        ("vamos_sim.data.collect", "from vamos_sim._cli_types import PathOrURL\n"),
        ("vamos_sim.terrain._sets", "from vamos_sim import __version__\n"),
        ("vamos_sim.cli", "from vamos_sim._cli_errors import guarded\n"),
        ("vamos_sim.viz._cli", "from vamos_sim.terrain import load_set\nimport numpy\n"),
    ],
)
def test_the_checker_lets_a_good_import_through(module: str, source: str) -> None:
    assert violations(module, source, is_package=module == "vamos_sim.sim") == []


def test_the_print_checker_finds_a_print_in_the_library_only() -> None:
    source = "import sys\n\ndef f():\n    print('x')\n    sys.stderr.write('y')\n"
    assert len(prints("vamos_sim.data.collect", source)) == 2
    assert prints("vamos_sim.data._cli", source) == []
    assert prints("vamos_sim.viz._cli_bench", source) == []
    assert prints("vamos_sim.demo", source) == []
    assert prints("vamos_sim.nav.bench", "def f(log):\n    log.info('x')\n") == []
