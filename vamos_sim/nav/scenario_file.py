"""Scenario files: a closed-loop scene as JSON plus a ``.npy`` height grid beside it.

::

    {"format": "vamos-sim scenario", "format_version": 1, "name": "my-scene",
     "heights": "my-scene.npy", "cell_size": 0.05,
     "start": [2.0, 8.0, -1.5708], "goal": [6.0, 1.0],
     "waypoints": [[4.0, 5.0]],
     "routes": [{"name": "ramp", "points": [[2.0, 8.0], [7.0, 5.0], [6.0, 1.0]]}]}

``heights``: a ``.npy`` path relative to the JSON file (read with ``allow_pickle=False``),
(rows, cols) real numbers, metres, row = y, column = x, the origin at the outer corner of cell
(0, 0) (:class:`~vamos_sim.terrain.Terrain`'s convention); ``cell_size`` metres; ``start`` x, y
metres and yaw radians; ``goal`` and each waypoint x, y metres. Optional keys carry the rest of
a :class:`~vamos_sim.nav.scenarios.Scenario`, with its defaults: ``waypoints`` ([]), ``routes``
([]; each ``name``, ``points`` and optionally ``weight`` (1.0) and ``mistake`` (false); read by
the scripted proposer only), ``seed`` (0), ``regions`` ({name: [x0, x1, y0, y1]}), ``track_m``
(3), ``mistake_rate`` (0.1), ``start_jitter`` ([0.3, 0.15]), ``goal_tolerance_m`` (0.8),
``temperature`` (0.1) and ``terrain`` ({"kind": "custom", "params": {}, "seed": null}: the
grid's provenance). Any other key is refused (a typo would otherwise be a default).

:func:`load_scenario` is the one way in for a ``--scenario`` value: one ending in ``.json`` is
a file (:func:`read_scenario`), anything else a built-in name
(:func:`~vamos_sim.nav.scenarios.get_scenario`); both give a ``Scenario`` that has passed
:func:`~vamos_sim.nav.scenarios.check_scenario`. :func:`write_scenario` writes any scenario in
this form (``vamos-sim scenario export``); reading it back gives the same scenario, field for
field, heights bit for bit. :func:`proposer_for` is the proposer a scenario runs with.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from vamos_sim.errors import UserError
from vamos_sim.nav.proposer import (
    Proposer,
    SamplerProposer,
    SamplerProposerConfig,
    ScriptedProposer,
    ScriptedProposerConfig,
)
from vamos_sim.nav.scenarios import Route, Scenario, check_scenario, get_scenario
from vamos_sim.outputs import atomic_write
from vamos_sim.terrain import Terrain

FORMAT = "vamos-sim scenario"
"""The ``format`` of a scenario file."""
FORMAT_VERSION = 1
"""Its layout version."""
SUFFIX = ".json"
"""A ``--scenario`` value ending in this is a file."""
REQUIRED = ("format", "format_version", "name", "heights", "cell_size", "start", "goal")
"""Keys every scenario file holds."""
OPTIONAL = (
    "waypoints",
    "routes",
    "seed",
    "regions",
    "track_m",
    "mistake_rate",
    "start_jitter",
    "goal_tolerance_m",
    "temperature",
    "terrain",
)
"""Keys a scenario file may hold (the ``Scenario``'s defaults otherwise)."""
DEFAULTS: dict[str, Any] = {
    f.name: f.default for f in dataclasses.fields(Scenario) if f.default is not dataclasses.MISSING
}
"""The ``Scenario``'s field defaults, the optional keys' defaults."""


def is_scenario_file(value: str | Path) -> bool:
    """Whether a ``--scenario`` value names a file (it ends in ``.json``) rather than a built-in."""
    return str(value).endswith(SUFFIX)


def load_scenario(value: str | Path, seed: int = 0) -> Scenario:
    """The scenario a ``--scenario`` value names: a file (``.json``; ``seed`` is not used, the
    file is one scene) or a built-in built from ``seed``; checked either way."""
    if is_scenario_file(value):
        return read_scenario(value)
    return get_scenario(str(value), seed)


# --- reading ------------------------------------------------------------------------------------


class _Reader:
    """Typed reads of one file's keys, each failure one line naming the file, key and fix."""

    def __init__(self, where: str) -> None:
        self.where = where

    def fail(self, message: str) -> NoReturn:
        raise UserError(f"{self.where}: {message}")

    def number(self, key: str, v: Any, *, what: str = "a number") -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            self.fail(f'"{key}" must be {what}, got {v!r}')
        return float(v)

    def integer(self, key: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(f'"{key}" must be an integer, got {v!r}')
        return int(v)

    def string(self, key: str, v: Any) -> str:
        if not isinstance(v, str) or not v:
            self.fail(f'"{key}" must be a non-empty string, got {v!r}')
        return v

    def point(self, key: str, v: Any, n: int, what: str) -> tuple[float, ...]:
        if not isinstance(v, list) or len(v) != n:
            self.fail(f'"{key}" must be a list of {n} numbers {what}, got {_short(v)}')
        return tuple(self.number(key, c, what=f"a list of {n} numbers {what}") for c in v)

    def points(self, key: str, v: Any, *, least: int) -> list[tuple[float, ...]]:
        if not isinstance(v, list) or len(v) < least:
            self.fail(f'"{key}" must be a list of at least {least} [x, y] points, got {_short(v)}')
        return [self.point(f"{key}[{i}]", p, 2, "[x, y] (metres)") for i, p in enumerate(v)]


def _short(v: Any) -> str:
    text = json.dumps(v) if not isinstance(v, float) or math.isfinite(v) else repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")


def read_scenario(path: str | Path) -> Scenario:
    """The scenario in the file ``path`` (module docstring), checked by
    :func:`~vamos_sim.nav.scenarios.check_scenario`. A bad file is a one-line ``UserError``
    naming the file, the key and the fix."""
    path = Path(path)
    r = _Reader(f"scenario file {str(path)!r}")
    if not path.is_file():
        r.fail("no such file; give a scenario JSON's path (`vamos-sim scenario export` writes one)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError) as e:
        r.fail(f"is not JSON ({e}); give a scenario file written as JSON")
    if not isinstance(doc, dict):
        r.fail(f"must hold a JSON object, got {type(doc).__name__}")
    for key in ("format", "format_version"):
        if key not in doc:
            r.fail(
                f'missing key "{key}" (a scenario file holds "format": {FORMAT!r}, '
                f'"format_version": {FORMAT_VERSION}); add it'
            )
    if doc.get("format") != FORMAT:
        r.fail(f'"format" must be {FORMAT!r}, got {doc.get("format")!r}; is this a scenario file?')
    version = doc.get("format_version")
    if version != FORMAT_VERSION or isinstance(version, bool):
        r.fail(
            f'unknown "format_version" {version!r}: this vamos-sim reads version {FORMAT_VERSION}; '
            "re-export the scenario with this version or upgrade vamos-sim"
        )
    missing = [k for k in REQUIRED if k not in doc]
    if missing:
        r.fail(f'missing key "{missing[0]}" (required: {", ".join(REQUIRED)}); add it')
    unknown = sorted(set(doc) - set(REQUIRED) - set(OPTIONAL))
    if unknown:
        r.fail(f'unknown key "{unknown[0]}"; valid keys: {", ".join((*REQUIRED, *OPTIONAL))}')
    terrain = _read_terrain(r, path, doc)
    start = r.point("start", doc["start"], 3, "[x m, y m, yaw rad]")
    goal = r.point("goal", doc["goal"], 2, "[x, y] (metres)")
    waypoints = r.points("waypoints", doc.get("waypoints", []), least=0)
    routes = _read_routes(r, doc.get("routes", []))
    regions_doc = doc.get("regions", {})
    if not isinstance(regions_doc, dict):
        r.fail(f'"regions" must be an object {{name: [x0, x1, y0, y1]}}, got {_short(regions_doc)}')
    regions = {
        str(k): r.point(f"regions.{k}", v, 4, "[x0, x1, y0, y1] (metres)")
        for k, v in regions_doc.items()
    }

    def opt(key: str) -> Any:
        return doc.get(key, DEFAULTS[key])

    jitter_doc = doc.get("start_jitter", list(DEFAULTS["start_jitter"]))
    jitter = r.point("start_jitter", jitter_doc, 2, "[position m, yaw rad]")
    sc = Scenario(
        name=r.string("name", doc["name"]),
        seed=r.integer("seed", doc.get("seed", 0)),
        terrain=terrain,
        start=(start[0], start[1], start[2]),
        goal=(goal[0], goal[1]),
        waypoints=tuple((p[0], p[1]) for p in waypoints),
        routes=routes,
        regions={k: (v[0], v[1], v[2], v[3]) for k, v in regions.items()},
        track_m=r.integer("track_m", opt("track_m")),
        mistake_rate=r.number("mistake_rate", opt("mistake_rate")),
        start_jitter=(jitter[0], jitter[1]),
        goal_tolerance_m=r.number("goal_tolerance_m", opt("goal_tolerance_m")),
        temperature=r.number("temperature", opt("temperature")),
    )
    return check_scenario(sc, r.where)


def _read_terrain(r: _Reader, path: Path, doc: dict[str, Any]) -> Terrain:
    cell = r.number("cell_size", doc["cell_size"], what="a cell size > 0 (metres)")
    if cell <= 0:
        r.fail(f'"cell_size" must be a cell size > 0 (metres), got {doc["cell_size"]!r}')
    name = doc["heights"]
    if not isinstance(name, str) or not name.endswith(".npy"):
        r.fail(
            f'"heights" must be the path of a .npy file (relative to the JSON), got {_short(name)}'
        )
    npy = path.parent / name
    if not npy.is_file():
        r.fail(f'"heights" {name!r}: no such file beside it ({str(npy)!r}); put the .npy there')
    try:
        h = np.load(npy, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        r.fail(
            f'"heights" {name!r} is not a plain .npy array ({e}); pickles are never loaded: save '
            "a float array with np.save(path, heights.astype(np.float32))"
        )
    if not isinstance(h, np.ndarray):
        r.fail(f'"heights" {name!r} is not a single .npy array; save one with np.save')
    if h.ndim != 2 or min(h.shape) < 2:
        r.fail(
            f'"heights" {name!r} must be a (rows, cols) grid of at least 2 x 2, got shape {h.shape}'
        )
    if h.dtype.kind not in "iuf":
        r.fail(f'"heights" {name!r} must hold real numbers (metres), got dtype {h.dtype}')
    bad = int(np.count_nonzero(~np.isfinite(h)))
    if bad:
        r.fail(
            f'"heights" {name!r} has {bad} NaN or infinite cells; fill them (every cell of a '
            "scenario's ground has a height)"
        )
    t = doc.get("terrain", {})
    if not isinstance(t, dict) or set(t) - {"kind", "params", "seed"}:
        r.fail(f'"terrain" must be an object with "kind", "params", "seed", got {_short(t)}')
    params = t.get("params", {})
    if not isinstance(params, dict):
        r.fail(f'"terrain.params" must be an object, got {_short(params)}')
    seed = t.get("seed")
    return Terrain(
        h,
        cell,
        kind=r.string("terrain.kind", t.get("kind", "custom")),
        params=params,
        seed=None if seed is None else r.integer("terrain.seed", seed),
    )


def _read_routes(r: _Reader, doc: Any) -> tuple[Route, ...]:
    if not isinstance(doc, list):
        r.fail(f'"routes" must be a list of {{"name", "points"}} objects, got {_short(doc)}')
    routes = []
    for i, d in enumerate(doc):
        key = f"routes[{i}]"
        if not isinstance(d, dict) or not {"name", "points"} <= set(d):
            r.fail(f'"{key}" must be an object with "name" and "points", got {_short(d)}')
        extra = sorted(set(d) - {"name", "points", "weight", "mistake"})
        if extra:
            r.fail(f'"{key}" has unknown key "{extra[0]}"; valid: name, points, weight, mistake')
        mistake = d.get("mistake", False)
        if not isinstance(mistake, bool):
            r.fail(f'"{key}.mistake" must be true or false, got {mistake!r}')
        pts = r.points(f"{key}.points", d["points"], least=2)
        routes.append(
            Route(
                name=r.string(f"{key}.name", d["name"]),
                points=np.asarray(pts, dtype=np.float64),
                weight=r.number(f"{key}.weight", d.get("weight", 1.0)),
                mistake=mistake,
            )
        )
    return tuple(routes)


# --- writing ------------------------------------------------------------------------------------


def scenario_doc(sc: Scenario, heights: str) -> dict[str, Any]:
    """The JSON object of ``sc``, its grid in the file ``heights`` (relative to the JSON)."""
    t = sc.terrain
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "name": sc.name,
        "heights": heights,
        "cell_size": t.cell_size,
        "start": [float(v) for v in sc.start],
        "goal": [float(v) for v in sc.goal],
        "waypoints": [[float(v) for v in w] for w in sc.waypoints],
        "routes": [
            {
                "name": r.name,
                "points": np.asarray(r.points, dtype=np.float64).tolist(),
                "weight": float(r.weight),
                "mistake": bool(r.mistake),
            }
            for r in sc.routes
        ],
        "seed": int(sc.seed),
        "regions": {k: [float(v) for v in b] for k, b in sc.regions.items()},
        "track_m": int(sc.track_m),
        "mistake_rate": float(sc.mistake_rate),
        "start_jitter": [float(v) for v in sc.start_jitter],
        "goal_tolerance_m": float(sc.goal_tolerance_m),
        "temperature": float(sc.temperature),
        "terrain": {"kind": t.kind, "params": t.params, "seed": t.seed},
    }


def write_scenario(sc: Scenario, out: str | Path, *, force: bool = False) -> tuple[Path, Path]:
    """Write ``sc`` as ``out`` (``.json``) and its heights as the ``.npy`` of the same stem
    beside it (the grid first, so the JSON never names a missing file); (json, npy) paths.
    An existing ``out`` is replaced only with ``force`` and only when it is a scenario file
    whose heights are that ``.npy``; anything else there is refused (one line), untouched."""
    out = Path(out)
    if not out.name.endswith(SUFFIX) or out.name == SUFFIX:
        raise UserError(f"--out {str(out)!r} must be a file name ending in {SUFFIX}")
    npy = out.with_suffix(".npy")
    if out.is_dir():
        raise UserError(f"--out {str(out)!r} is a directory; give a FILE.json path")
    if out.exists():
        if _scenario_heights(out) != npy.name:
            raise UserError(
                f"--out {str(out)!r} exists and is not a scenario file with heights "
                f"{npy.name!r}; give another --out (it is left as it is)"
            )
        if not force:
            raise UserError(
                f"--out {str(out)!r} exists; give --force to replace it, or another --out"
            )
    elif npy.exists():
        raise UserError(
            f"{str(npy)!r} exists beside --out {str(out)!r} and no scenario file names it; "
            "give another --out (it is left as it is)"
        )
    if npy.is_dir():
        raise UserError(f"{str(npy)!r} is a directory; give another --out")
    out.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.save(buf, sc.terrain.heights, allow_pickle=False)
    atomic_write(npy, buf.getvalue())
    doc = scenario_doc(sc, npy.name)  # a key a line, each value compact
    lines = [f" {json.dumps(k)}: {json.dumps(v, allow_nan=False)}" for k, v in doc.items()]
    atomic_write(out, "{\n" + ",\n".join(lines) + "\n}\n")
    return out, npy


def _scenario_heights(path: Path) -> str | None:
    """The ``heights`` of the scenario file at ``path``; None if it is not one."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        return None
    h = doc.get("heights")
    return h if isinstance(h, str) else None


# --- the proposer a scenario runs with ----------------------------------------------------------


PROPOSERS = ("sampler", "scripted")
"""The proposers built in: the route-free sampler and the scripted planner along the routes."""


def default_proposer(value: str | Path) -> str:
    """The proposer a ``--scenario`` value runs with when none is given: ``"sampler"`` for a
    file (its routes, if any, are the author's, not the planner's), ``"scripted"`` for a
    built-in (whose routes are what the paper's scripted planner is told)."""
    return "sampler" if is_scenario_file(value) else "scripted"


def proposer_for(sc: Scenario, proposer: str = "scripted") -> Proposer:
    """The proposer ``proposer`` set up for ``sc``, sampling at the scene's ``temperature`` and
    ``mistake_rate``: ``"sampler"`` (:class:`~vamos_sim.nav.proposer.SamplerProposer`, told no
    routes) or ``"scripted"`` (along its routes; a scene without a route that is not a mistake
    is refused: the scripted proposer would be left with the straight line at the goal, a
    guess, not a planner). ``"planner:DIR"`` (a trained planner) is not built yet."""
    if proposer.startswith("planner:"):
        raise UserError(
            f"proposer {proposer!r} is not built yet (a trained planner is issue 28's); use "
            "proposer 'sampler' or 'scripted'"
        )
    if proposer not in PROPOSERS:
        raise UserError(
            f"unknown proposer {proposer!r}; valid: {', '.join(repr(p) for p in PROPOSERS)} "
            "('planner:DIR' is not built yet)"
        )
    if proposer == "sampler":
        return SamplerProposer(
            SamplerProposerConfig(temperature=sc.temperature, mistake_rate=sc.mistake_rate)
        )
    if not any(not r.mistake for r in sc.routes):
        raise UserError(
            f"scenario {sc.name!r} has no routes, and the scripted proposer proposes along "
            "routes; run it with proposer 'sampler' (told no routes), or add \"routes\": "
            '[{"name": ..., "points": [[x, y], ...]}] to the file'
        )
    cfg = ScriptedProposerConfig(temperature=sc.temperature)
    return ScriptedProposer(cfg, mistake_rate=sc.mistake_rate)
