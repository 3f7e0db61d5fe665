"""The two scenes of issue [worlds]'s "Why", rebuilt as scenario files (their geometry as the
issue states it; the numbers not stated there are this script's):

- ``stairs-minus-y``: a flight of 4 risers of 0.13 m (0.4 m runs) rising along -y with a ramp
  (slope 0.12) beside it, 1.5 m of the terrace's face between them, both up to one terrace; the
  start 7.8 m before the flight's first riser, facing up it; the goal on the terrace.
- ``wall-side-gap``: a 0.8 m wall across the straight line from the start to the goal, one
  1.6 m gap in it to one side (2.4-4.0 m off the line).

    python scripts/failing_scenes.py --out examples/scenarios
    vamos-sim bench --scenario examples/scenarios/stairs-minus-y.json --robot hound --runs 30

Routes are in the files for ``--proposer scripted``; the default proposer of a file, the
route-free sampler, never reads them.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from vamos_sim.nav.scenario_file import write_scenario
from vamos_sim.nav.scenarios import CELL, WALL, Route, Scenario, check_scenario
from vamos_sim.terrain import Terrain, cell_grid


def stairs_minus_y() -> Scenario:
    x, y = cell_grid(10.0, 16.0, CELL)
    rise, run, n, slope = 0.13, 0.4, 4, 0.12
    top = n * rise
    y_p = 3.0  # the terrace: y < y_p
    h = np.where(y < y_p, top, 0.0)
    stairs = (x >= 1.0) & (x < 4.0) & (y >= y_p) & (y < y_p + run * (n - 1))
    h[stairs] = top - rise * (np.floor((y[stairs] - y_p) / run) + 1)
    ramp_len = top / slope
    ramp = (x >= 5.5) & (x < 8.5) & (y >= y_p) & (y < y_p + ramp_len)
    h[ramp] = top - (y[ramp] - y_p) * slope
    first_riser = y_p + run * (n - 1)
    start = (2.5, first_riser + 7.8, -math.pi / 2)
    goal = (5.0, 1.5)
    routes = (
        Route(
            name="ramp", points=np.array([start[:2], (7.0, y_p + ramp_len + 1.0), (7.0, 2.2), goal])
        ),
        Route(
            name="stairs", points=np.array([start[:2], (2.5, first_riser + 0.8), (2.5, 2.2), goal])
        ),
    )
    t = Terrain(
        h.astype(np.float32), CELL, kind="stairs-minus-y", params={"rise": rise, "slope": slope}
    )
    return Scenario(
        name="stairs-minus-y",
        seed=0,
        terrain=t,
        start=start,
        goal=goal,
        routes=routes,
        regions={
            "stairs": (1.0, 4.0, y_p, first_riser + 0.2),
            "ramp": (5.5, 8.5, y_p, y_p + ramp_len),
        },
        mistake_rate=0.1,
        temperature=0.3,
    )


def wall_side_gap() -> Scenario:
    x, y = cell_grid(14.0, 10.0, CELL)
    h = np.zeros_like(x)
    wall = (x >= 6.0) & (x < 6.4) & ~((y >= 6.4) & (y < 8.0))
    h[wall] = WALL
    start, goal = (1.5, 4.0, 0.0), (12.0, 4.0)
    routes = (
        Route(name="gap", points=np.array([start[:2], (5.0, 7.2), (7.4, 7.2), goal])),
        Route(name="straight", points=np.array([start[:2], goal]), mistake=True),
    )
    t = Terrain(h.astype(np.float32), CELL, kind="wall-side-gap", params={"gap_y": [6.4, 8.0]})
    return Scenario(
        name="wall-side-gap",
        seed=0,
        terrain=t,
        start=start,
        goal=goal,
        routes=routes,
        regions={"gap": (5.8, 6.6, 6.4, 8.0)},
        mistake_rate=0.1,
        temperature=0.3,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("examples/scenarios"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for sc in (stairs_minus_y(), wall_side_gap()):
        check_scenario(sc, sc.name)
        path, _ = write_scenario(sc, args.out / f"{sc.name}.json", force=True)
        print(path)


if __name__ == "__main__":
    main()
