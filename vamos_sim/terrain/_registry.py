"""One registry of terrain kinds: ``name -> (generator, config type, difficulty map)``."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from vamos_sim.terrain._checks import check_difficulty, check_override_type
from vamos_sim.terrain._terrain import Terrain

C = TypeVar("C")


@dataclass(frozen=True)
class TerrainKind(Generic[C]):
    """A registered terrain generator.

    ``generate(cfg, rng) -> Terrain`` is pure: it reads ``cfg`` (never mutates it) and draws every
    random number from ``rng``. ``at_difficulty(cfg, d) -> cfg`` maps a difficulty in [0, 1] into
    the kind's parameter ranges (0 = easiest, 1 = the paper's hardest) for curricula.
    """

    name: str
    generate: Callable[[C, np.random.Generator], Terrain]
    config_type: type[C]
    at_difficulty: Callable[[C, float], C]


_KINDS: dict[str, TerrainKind[Any]] = {}

#: The paper's five kinds (appendix "Terrain Generation"), in registration order: what a terrain
#: set holds unless it names its kinds (``paper_1000``; the feature kinds registered after them,
#: steps, ditches, walls, boxes and clutter, are the ``affordance_mix`` preset's additions).
PAPER_KINDS: tuple[str, ...] = ("stairs", "ramp", "wfc", "mounds", "irregular_stairs")


def register(kind: TerrainKind[Any]) -> TerrainKind[Any]:
    """Add a kind to the registry (names are unique)."""
    if kind.name in _KINDS:
        raise ValueError(f"terrain kind {kind.name!r} is already registered")
    _KINDS[kind.name] = kind
    return kind


def kinds() -> tuple[str, ...]:
    """The registered kind names, in registration order."""
    return tuple(_KINDS)


def get_kind(name: str) -> TerrainKind[Any]:
    """Look up a kind by name; an unknown name is an error that lists the known kinds."""
    try:
        return _KINDS[name]
    except KeyError:
        raise ValueError(
            f"unknown terrain kind {name!r}; known kinds: {', '.join(_KINDS) or '(none)'}"
        ) from None


def make_config(name: str, *, difficulty: float | None = None, **overrides: Any) -> Any:
    """The config for ``name``: defaults, then the difficulty map, then explicit overrides."""
    kind = get_kind(name)
    cfg = kind.config_type()
    if difficulty is not None:
        cfg = kind.at_difficulty(cfg, check_difficulty(difficulty))
    if overrides:
        names = {f.name for f in dataclasses.fields(cfg)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ValueError(
                f"unknown parameter(s) {unknown} for terrain kind {name!r}; "
                f"valid parameters: {sorted(names)}"
            )
        defaults = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
        for key, value in overrides.items():
            check_override_type(type(cfg).__name__, key, value, defaults[key])
        cfg = dataclasses.replace(cfg, **overrides)
    return cfg


def generate(kind: str, *, seed: int, difficulty: float | None = None, **overrides: Any) -> Terrain:
    """Generate one terrain of ``kind`` from ``seed``.

    Same ``(kind, seed, difficulty, overrides)``, bit-identical heights. ``difficulty`` in [0, 1]
    maps into the kind's ranges; explicit ``overrides`` (config field names) win over it.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")
    cfg = make_config(kind, difficulty=difficulty, **overrides)
    terrain = get_kind(kind).generate(cfg, np.random.default_rng(int(seed)))
    return dataclasses.replace(terrain, seed=seed)
