"""Robots from other packages: the entry-point group ``vamos_sim.robots``.

A package adds a robot by publishing, in its ``pyproject.toml``::

    [project.entry-points."vamos_sim.robots"]
    jackal = "vamos_sim_jackal:robot"

where the object is a :class:`~vamos_sim.robots.RobotSpec` whose ``name`` is the entry point's
name, or a callable of no arguments returning one. Each is loaded and checked
(``validate_robot``) when the registry is first read. One that does not load, fails a check, or
takes a name already registered (a built-in robot's or an earlier plugin's) is refused with a
one-line reason naming the plugin and the part; it is logged as a warning, and using its name
raises the reason. Nothing is overridden silently.
"""

from __future__ import annotations

import logging
from importlib import metadata

from vamos_sim.robots._checks import RobotCheckError, validate_robot
from vamos_sim.robots.base import RobotSpec

log = logging.getLogger(__name__)

GROUP = "vamos_sim.robots"
"""The entry-point group robots are registered under."""


def _describe(ep: metadata.EntryPoint) -> str:
    """``DIST VERSION (NAME = VALUE)``, or ``(NAME = VALUE)`` when the distribution is unknown."""
    dist = getattr(ep, "dist", None)
    who = f"{dist.name} {dist.version} " if dist is not None else ""
    return f"{who}({ep.name} = {ep.value})"


def _load(ep: metadata.EntryPoint) -> RobotSpec:
    """The entry point's RobotSpec (calling it if it is a factory); errors name the part."""
    try:
        obj = ep.load()
    except Exception as e:
        raise RobotCheckError(
            f"entry point: cannot import {ep.value!r} ({type(e).__name__}: {e})"
        ) from None
    if not isinstance(obj, RobotSpec) and callable(obj):
        try:
            obj = obj()
        except Exception as e:
            raise RobotCheckError(
                f"entry point: {ep.value!r}() failed ({type(e).__name__}: {e})"
            ) from None
    if not isinstance(obj, RobotSpec):
        raise RobotCheckError(
            f"entry point: {ep.value!r} is a {type(obj).__name__}, not a vamos_sim.robots."
            "RobotSpec (or a function returning one)"
        )
    if obj.name != ep.name:
        raise RobotCheckError(
            f"name: the entry point is named {ep.name!r} but its RobotSpec is {obj.name!r}; "
            "give both the same name"
        )
    validate_robot(obj)
    return obj


def load_plugins(
    builtin: dict[str, RobotSpec], builtin_source: str
) -> tuple[dict[str, RobotSpec], dict[str, str], dict[str, str]]:
    """(robots, their sources, refused names -> reason): the built-ins, then each plugin of the
    group (sorted by name, then distribution) that loads, passes ``validate_robot`` and takes a
    free name."""
    specs = dict(builtin)
    sources = dict.fromkeys(builtin, builtin_source)
    refused: dict[str, str] = {}
    eps = sorted(
        metadata.entry_points(group=GROUP),
        key=lambda e: (e.name, getattr(getattr(e, "dist", None), "name", "")),
    )
    for ep in eps:
        where = _describe(ep)
        if ep.name in specs:
            taken = "the built-in robot" if sources[ep.name] == builtin_source else sources[ep.name]
            reason = (
                f"robot plugin {where} refused: name {ep.name!r} is taken by {taken}; rename the "
                "plugin's robot (entry point and RobotSpec.name) or uninstall it"
            )
            if sources[ep.name] != builtin_source:
                # Two plugins claim one name: neither is used; the name is ambiguous.
                specs.pop(ep.name)
                sources.pop(ep.name)
            refused[ep.name] = reason
            log.warning("%s", reason)
            continue
        if ep.name in refused:
            continue
        try:
            spec = _load(ep)
        except RobotCheckError as e:
            refused[ep.name] = f"robot plugin {where} refused: {e}"
            log.warning("%s", refused[ep.name])
            continue
        specs[ep.name] = spec
        sources[ep.name] = f"plugin {where}"
    return specs, sources, refused
