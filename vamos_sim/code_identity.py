"""What a piece of code *does*, as a hash: the definitions reachable from an entry point.

``code_hash(entry, ...)`` walks from the entry points (functions, classes) through every name
their code uses to the module-level definitions it names (functions, classes, constants, and the
names imported from other modules of the same packages, followed to where they are defined),
and hashes the set of those definitions' syntax trees with docstrings removed (comments are not
in a syntax tree). So:

- a docstring or comment edit changes nothing, nor does moving a definition unchanged to another
  module (the set of definitions is the same; a module's name is not part of it);
- any edit to the code the entry points can reach changes the hash, and so does reaching other
  code (a new call).

Only the packages of the entry points and ``vamos_sim`` itself are followed; other libraries
(numpy, mujoco) count by their version where a caller records it, not here. Code reached only
by name at run time (``importlib.import_module("...")``, ``getattr(module, "name")``) is not
seen: the project does not dispatch that way below its CLI. This module imports no layer.
"""

from __future__ import annotations

import ast
import copy
import functools
import hashlib
import importlib
import importlib.util
import inspect
from collections.abc import Iterable, Iterator
from typing import Any

#: (module name, top-level name) of one definition.
_Key = tuple[str, str]


def code_hash(*entries: Any, packages: Iterable[str] = (), opaque: Iterable[Any] = ()) -> str:
    """sha256 of the definitions reachable from ``entries`` (module docstring).

    entries: functions, classes or bound/partial callables. packages: top-level package names
    to follow besides ``vamos_sim`` and the entries' own. opaque: definitions neither hashed
    nor followed (what a caller identifies otherwise, e.g. the robot registry, whose robots a
    data set names by their own identity)."""
    h = hashlib.sha256()
    for d in sorted({d for key in _walk(entries, packages, opaque) for d in _dumps(key)}):
        h.update(d.encode())
        h.update(b"\n")
    return h.hexdigest()


def definitions(
    *entries: Any, packages: Iterable[str] = (), opaque: Iterable[Any] = ()
) -> list[str]:
    """``module:name`` of every definition ``code_hash`` covers (for a reader asking why a
    hash changed)."""
    return sorted(f"{m}:{n}" for m, n in _walk(entries, packages, opaque))


def _walk(entries: Iterable[Any], packages: Iterable[str], opaque: Iterable[Any]) -> set[_Key]:
    start = [_key_of(e) for e in entries]
    roots = {"vamos_sim", *packages} | {k[0].partition(".")[0] for k in start}
    return _reachable(start, frozenset(roots), frozenset(_key_of(o) for o in opaque))


# --- entry points ------------------------------------------------------------------------------


def _key_of(obj: Any) -> _Key:
    """(module, top-level name) where ``obj`` is defined."""
    while isinstance(obj, functools.partial):
        obj = obj.func
    obj = inspect.unwrap(getattr(obj, "__func__", obj))
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if not isinstance(module, str) or not isinstance(qualname, str):
        raise TypeError(f"code_hash needs functions or classes, got {obj!r}")
    return module, qualname.split(".")[0]


# --- the walk ----------------------------------------------------------------------------------


def _reachable(start: list[_Key], roots: frozenset[str], opaque: frozenset[_Key]) -> set[_Key]:
    seen: set[_Key] = set()
    todo = list(start)
    while todo:
        key = _resolve(*todo.pop(), roots)
        if key is None or key in seen or key in opaque:
            continue
        seen.add(key)
        todo.extend(_uses(key, roots))
    return seen


def _ours(module: str, roots: frozenset[str]) -> bool:
    return module.partition(".")[0] in roots


def _resolve(module: str, name: str, roots: frozenset[str]) -> _Key | None:
    """Follow imports to the module that defines ``name``; None outside ``roots`` (or for a
    name the module does not bind at top level: a builtin)."""
    for _ in range(32):
        if not _ours(module, roots):
            return None
        binding = _bindings(module).get(name)
        if binding is None:
            return None  # a builtin, or a submodule (followed where its attributes are used)
        if binding[0] == "def":
            return module, name
        if binding[0] == "module":
            return None  # a module is a namespace: its attributes are followed where used
        module, name = binding[1], binding[2]
    return None


def _source(module: str) -> str | None:
    """The source text of ``module``; None for a module without Python source."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
        return None
    with open(spec.origin, encoding="utf-8") as f:
        return f.read()


@functools.cache
def _tree(module: str) -> ast.Module:
    text = _source(module)
    return ast.Module(body=[], type_ignores=[]) if text is None else ast.parse(text)


def _is_package(module: str) -> bool:
    spec = importlib.util.find_spec(module)
    return bool(spec is not None and spec.submodule_search_locations is not None)


def _absolute(module: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    package = module if _is_package(module) else module.rpartition(".")[0]
    return importlib.util.resolve_name("." * node.level + (node.module or ""), package)


@functools.cache
def _bindings(module: str) -> dict[str, tuple[str, ...]]:
    """Top-level name -> ("def",) | ("import", module, name) | ("module", module)."""
    out: dict[str, tuple[str, ...]] = {}
    for node in _tree(module).body:
        for name, binding in _binds(module, node):
            out.setdefault(name, binding)
    return out


def _binds(module: str, node: ast.stmt) -> Iterator[tuple[str, tuple[str, ...]]]:
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        yield node.name, ("def",)
    elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
        targets = node.targets if isinstance(node, ast.Assign) else [node.target]
        for t in targets:
            for n in ast.walk(t):
                if isinstance(n, ast.Name):
                    yield n.id, ("def",)
    elif isinstance(node, ast.ImportFrom):
        src = _absolute(module, node)
        for a in node.names:
            yield a.asname or a.name, ("import", src, a.name)
    elif isinstance(node, ast.Import):
        for a in node.names:
            yield (
                a.asname or a.name.partition(".")[0],
                (
                    "module",
                    a.name if a.asname else a.name.partition(".")[0],
                ),
            )
    elif isinstance(node, (ast.If, ast.Try)):
        for child in [*node.body, *getattr(node, "orelse", []), *getattr(node, "finalbody", [])]:
            yield from _binds(module, child)


@functools.cache
def _is_submodule(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def _nodes(key: _Key) -> list[ast.stmt]:
    """The top-level statements of ``key``'s module that define or modify its name."""
    module, name = key
    out: list[ast.stmt] = []
    for node in _tree(module).body:
        if any(n == name and b[0] == "def" for n, b in _binds(module, node)):
            out.append(node)
        elif isinstance(node, (ast.Assign, ast.AugAssign)) and any(
            isinstance(t, ast.Attribute) and _base_name(t) == name
            for t in (node.targets if isinstance(node, ast.Assign) else [node.target])
        ):
            out.append(node)  # ``factory.attr = ...`` after the definition
    return out


def _base_name(node: ast.expr) -> str | None:
    while isinstance(node, (ast.Attribute, ast.Subscript)):
        node = node.value
    return node.id if isinstance(node, ast.Name) else None


def _uses(key: _Key, roots: frozenset[str]) -> Iterator[_Key]:
    """The (module, name) pairs the definition of ``key`` names."""
    module = key[0]
    binds = _bindings(module)
    for stmt in _nodes(key):
        local: dict[str, tuple[str, ...]] = {}
        for node in ast.walk(stmt):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for name, binding in _binds(module, node):
                    local[name] = binding
                    if binding[0] == "import":
                        yield binding[1], binding[2]
        for node in ast.walk(stmt):
            chain = _chain(node)
            if not chain:
                continue
            head, attrs = chain[0], chain[1:]
            found = local.get(head) or binds.get(head)
            if found is None:
                continue
            binding = found
            if binding[0] == "import" and _ours(binding[1], roots):
                sub = f"{binding[1]}.{binding[2]}"
                if _is_submodule(sub):
                    binding = ("module", sub)  # ``from package import module``
            if binding[0] == "def":
                yield module, head
            elif binding[0] == "import":
                yield binding[1], binding[2]
            elif binding[0] == "module" and attrs and _ours(binding[1], roots):
                # mod.sub.name: walk down the dotted path to the first non-module name.
                mod = binding[1]
                for a in attrs:
                    if _is_submodule(f"{mod}.{a}"):
                        mod = f"{mod}.{a}"
                        continue
                    yield mod, a
                    break


def _chain(node: ast.AST) -> list[str]:
    """``a.b.c`` -> ["a", "b", "c"] for a Name or an Attribute chain on a Name, else []."""
    if isinstance(node, ast.Name):
        return [node.id]
    if not isinstance(node, ast.Attribute):
        return []
    attrs: list[str] = []
    cur: ast.expr = node
    while isinstance(cur, ast.Attribute):
        attrs.append(cur.attr)
        cur = cur.value
    return [cur.id, *reversed(attrs)] if isinstance(cur, ast.Name) else []


# --- what is hashed ----------------------------------------------------------------------------


def _dumps(key: _Key) -> list[str]:
    return [ast.dump(_strip(node), include_attributes=False) for node in _nodes(key)]


def _strip(node: ast.stmt) -> ast.stmt:
    """A copy of ``node`` without docstrings: every statement that is a bare string (a
    docstring, a dataclass field's docstring) is dropped; a body left empty gets ``pass``."""
    node = copy.deepcopy(node)
    for n in ast.walk(node):
        for field in ("body", "orelse", "finalbody"):
            body = getattr(n, field, None)
            if isinstance(body, list) and body and isinstance(body[0], ast.stmt):
                kept = [s for s in body if not _is_string_stmt(s)]
                setattr(n, field, kept or [ast.Pass()])
    return node


def _is_string_stmt(s: ast.stmt) -> bool:
    return (
        isinstance(s, ast.Expr)
        and isinstance(s.value, ast.Constant)
        and isinstance(s.value.value, str)
    )
