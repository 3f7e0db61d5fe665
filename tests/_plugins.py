"""Robot plugins for tests: a distribution's metadata written onto ``sys.path``, so that
``importlib.metadata`` finds its ``vamos_sim.robots`` entry points exactly as it finds an
installed package's (no pip, no network)."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from vamos_sim.robots import reload_robots

#: The worked example, outside the package.
JACKAL_SRC = Path(__file__).resolve().parents[1] / "examples" / "jackal_plugin" / "src"


def write_dist(
    root: Path,
    name: str,
    entry_points: dict[str, str],
    *,
    version: str = "0.1.0",
    modules: dict[str, str] | None = None,
) -> Path:
    """Write ``NAME-VERSION.dist-info`` (METADATA, entry_points.txt under ``vamos_sim.robots``)
    and the given modules (``{"mod": "source"}``) into ``root``; returns ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = "".join(f"{k} = {v}\n" for k, v in entry_points.items())
    (info / "entry_points.txt").write_text(f"[vamos_sim.robots]\n{lines}")
    for mod, src in (modules or {}).items():
        (root / f"{mod}.py").write_text(src)
    return root


@contextmanager
def plugins_on_path(*roots: Path) -> Iterator[None]:
    """Within the block, ``roots`` are on ``sys.path`` (first) and the registry is rediscovered;
    restored (and rediscovered) on exit."""
    old_path = list(sys.path)
    old_modules = set(sys.modules)
    sys.path[:0] = [str(r) for r in roots]
    importlib.invalidate_caches()
    try:
        reload_robots()
        yield
    finally:
        sys.path[:] = old_path
        for mod in set(sys.modules) - old_modules:
            if mod.startswith(("vamos_sim_jackal", "badbot")):
                del sys.modules[mod]
        importlib.invalidate_caches()
        reload_robots()


@contextmanager
def jackal_registered(tmp: Path) -> Iterator[None]:
    """The example Jackal plugin registered through its entry point (as ``pip install -e
    examples/jackal_plugin`` would), for the block."""
    meta = write_dist(tmp / "jackal_dist", "vamos-sim-jackal", {"jackal": "vamos_sim_jackal:robot"})
    with plugins_on_path(meta, JACKAL_SRC):
        yield
