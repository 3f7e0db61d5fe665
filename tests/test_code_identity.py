"""The code identities of data sets: docstrings, comments and moves change nothing; behaviour does.

``code_hash`` is tested on a throw-away package written to ``tmp_path`` (edited between hashes),
and ``controller_identity`` / ``rows_code_hash`` on the real robots with every source file of
``vamos_sim/robots`` rewritten: docstrings and comments edited, then one constant changed.
"""

from __future__ import annotations

import ast
import importlib
import io
import sys
import textwrap
import tokenize
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from vamos_sim import code_identity
from vamos_sim.code_identity import code_hash, definitions
from vamos_sim.robots import get_robot, robots

CTL = '''
"""A controller."""
from pkgx.helpers import GAIN, clip


def make(model):
    """Factory."""
    return Ctl(model)  # build it


class Ctl:
    """Drives."""

    rate: float = 2.0
    """Field docstring."""

    def __init__(self, model):
        self.model = model

    def __call__(self, x):
        return clip(x * GAIN * self.rate)
'''
HELPERS = '''
"""Helpers."""
GAIN = 3.0


def clip(x):
    """Clip."""
    return max(-1.0, min(1.0, x))


def unused():
    return 42
'''


@pytest.fixture
def pkg(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[..., str]]:
    """Write ``pkgx`` (modules given as text) and hash from ``pkgx.ctl.make``."""
    monkeypatch.syspath_prepend(str(tmp_path))

    def write_and_hash(**modules: str) -> str:
        root = tmp_path / "pkgx"
        if root.exists():
            for f in root.glob("*.py"):
                f.unlink()
        root.mkdir(exist_ok=True)
        (root / "__init__.py").write_text("")
        for name, text in modules.items():
            (root / f"{name}.py").write_text(textwrap.dedent(text))
        _forget("pkgx")
        return code_hash(importlib.import_module("pkgx.ctl").make)

    yield write_and_hash
    _forget("pkgx")


def _forget(prefix: str) -> None:
    for m in [m for m in sys.modules if m == prefix or m.startswith(prefix + ".")]:
        del sys.modules[m]
    importlib.invalidate_caches()
    code_identity._tree.cache_clear()
    code_identity._bindings.cache_clear()
    code_identity._is_submodule.cache_clear()


def test_docstrings_comments_and_unreached_code_change_nothing(pkg: Callable[..., str]) -> None:
    base = pkg(ctl=CTL, helpers=HELPERS)
    edited = CTL.replace('"""Factory."""', '"""Another docstring."""').replace(
        "# build it", "# a new comment"
    )
    assert pkg(ctl=edited, helpers=HELPERS) == base
    assert pkg(ctl=CTL, helpers=HELPERS.replace("return 42", "return 43")) == base
    assert pkg(ctl=CTL.replace('    """Field docstring."""\n', ""), helpers=HELPERS) == base


def test_moving_a_definition_unchanged_changes_nothing(pkg: Callable[..., str]) -> None:
    base = pkg(ctl=CTL, helpers=HELPERS)
    # clip moves from helpers.py into a new module; helpers re-exports it.
    moved = HELPERS.replace(
        'def clip(x):\n    """Clip."""\n    return max(-1.0, min(1.0, x))\n',
        "from pkgx.maths import clip  # noqa: F401\n",
    )
    maths = 'def clip(x):\n    """Clip."""\n    return max(-1.0, min(1.0, x))\n'
    assert pkg(ctl=CTL, helpers=moved, maths=maths) == base


@pytest.mark.parametrize(
    ("module", "old", "new"),
    [
        ("helpers", "GAIN = 3.0", "GAIN = 3.5"),  # a constant it reads
        ("helpers", "min(1.0, x)", "min(0.9, x)"),  # a helper it calls
        ("ctl", "rate: float = 2.0", "rate: float = 2.5"),  # a class default
        ("ctl", "x * GAIN", "x + GAIN"),  # its own arithmetic
    ],
)
def test_a_change_of_behaviour_changes_the_hash(
    pkg: Callable[..., str], module: str, old: str, new: str
) -> None:
    base = pkg(ctl=CTL, helpers=HELPERS)
    texts = {"ctl": CTL, "helpers": HELPERS}
    assert old in texts[module]
    texts[module] = texts[module].replace(old, new)
    assert pkg(**texts) != base


def test_the_spot_identity_reaches_the_policy_and_the_trot() -> None:
    names = definitions(get_robot("spot").make_controller)
    for d in (
        "vamos_sim.robots.learned:ResidualTrotPolicy",
        "vamos_sim.robots.actor:build_actor",
        "vamos_sim.robots.gait:TrotGait",
        "vamos_sim.robots.observations:policy_observation",
    ):
        assert d in names


# --- the real robots ---------------------------------------------------------------------------


def _reworded(source: str) -> str:
    """``source`` with every docstring reworded and a comment on every code line."""
    tree = ast.parse(source)
    lines = source.splitlines(keepends=True)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            v = body[0].value
            if isinstance(v, ast.Constant) and isinstance(v.value, str):
                start, end = body[0].lineno - 1, body[0].end_lineno or body[0].lineno
                indent = lines[start][: len(lines[start]) - len(lines[start].lstrip())]
                lines[start:end] = [f'{indent}"""Reworded."""\n'] + [""] * (end - start - 1)
    text = "".join(lines)
    out = []
    toks = tokenize.generate_tokens(io.StringIO(text).readline)
    ends = {t.start[0] for t in toks if t.type == tokenize.NEWLINE}
    for i, line in enumerate(text.splitlines(), start=1):
        out.append(line + ("  # note" if i in ends and "#" not in line else ""))
    return "\n".join(out) + "\n"


def _identities() -> dict[str, str]:
    from vamos_sim.data.rows import controller_identity, rows_code_hash

    rows_code_hash.cache_clear()
    ids = {r: controller_identity(get_robot(r))["hash"] for r in robots()}
    return ids | {"rows_code": rows_code_hash()}


def _with_sources(monkeypatch: pytest.MonkeyPatch, edit: Callable[[str, str], str]) -> None:
    """Make ``code_identity`` read every ``vamos_sim.robots`` module through ``edit``."""
    real = code_identity._source

    def source(module: str) -> str | None:
        text = real(module)
        if text is not None and module.startswith("vamos_sim.robots"):
            return edit(module, text)
        return text

    monkeypatch.setattr(code_identity, "_source", source)
    _forget("__no_module__")


def test_rewording_every_robots_docstring_and_comment_keeps_every_identity(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    before = _identities()
    _with_sources(monkeypatch, lambda _m, text: _reworded(text))
    try:
        assert _identities() == before
    finally:
        monkeypatch.undo()
        _forget("__no_module__")


@pytest.mark.parametrize(
    ("module", "old", "new", "changed"),
    [
        (
            "vamos_sim.robots.hound",
            "lookahead_m: float = ",
            "lookahead_m: float = 0.01 + ",
            "hound",
        ),
        ("vamos_sim.robots.gait", "STEP_LEAD = ", "STEP_LEAD = 0.001 + ", "spot"),
    ],
)
def test_a_behaviour_edit_in_robots_changes_that_robots_identity(
    monkeypatch: pytest.MonkeyPatch, module: str, old: str, new: str, changed: str
) -> None:
    before = _identities()
    real = code_identity._source(module)
    assert real is not None and old in real, (module, old)
    _with_sources(monkeypatch, lambda m, text: text.replace(old, new) if m == module else text)
    try:
        after = _identities()
    finally:
        monkeypatch.undo()
        _forget("__no_module__")
    assert after[changed] != before[changed]
    other = "spot" if changed == "hound" else "hound"
    assert after[other] == before[other]


def test_a_closed_loop_driver_edit_changes_no_data_identity(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The nav drivers are robot code the rows never run: editing one leaves every identity."""
    before = _identities()
    module, old, new = "vamos_sim.robots.drivers", "yaw_gain: float = 2.0", "yaw_gain: float = 2.5"
    real = code_identity._source(module)
    assert real is not None and old in real
    _with_sources(monkeypatch, lambda m, text: text.replace(old, new) if m == module else text)
    try:
        assert _identities() == before
    finally:
        monkeypatch.undo()
        _forget("__no_module__")


def test_the_specs_placement_values_are_in_the_identity() -> None:
    from dataclasses import replace

    from vamos_sim.data.rows import controller_identity

    spec = get_robot("hound")
    base = controller_identity(spec)["hash"]
    assert controller_identity(replace(spec, rest_height=spec.rest_height + 0.01))["hash"] != base
    assert controller_identity(replace(spec, settle_s=spec.settle_s + 0.1))["hash"] != base
    assert controller_identity(replace(spec, description="reworded"))["hash"] == base
