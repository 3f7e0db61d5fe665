"""Can the robot stand where a rollout starts? Physics against controller, per terrain kind.

    .venv/bin/python scripts/stand_check.py [--placements 64] [--seconds 2] [--seed 11]

For each kind of the paper's generators (one terrain per kind, ``--seed``) the Spot-proxy is
placed at ``--placements`` random positions and yaws (1.5 m from the edges) and held for
``--seconds`` with a zero command, four ways:

- ``tilted + stand-pose PD``: the base tilted with the ground (the plane under the feet), the
  legs fitted to it, then ``DefaultPosePD`` holding the flat-ground stand pose: what the data
  starts were before the settle phase;
- ``tilted + perceptive stand``: the same placement, held by the trot's zero-command stand
  (feet held where they are, body level): the controller alone changed;
- ``level + fixed joints``: the base placed level, the legs fitted to the ground, and a PD
  holding exactly those joint angles (no feedback): the physics of the placement alone;
- ``level + perceptive stand``: the default (``RobotSpec.placement_tilt = 0`` and the trot's
  stand), what every data rollout's settle phase does.

A placement "falls" when the base tilts past 45 deg, drops more than 0.3 m, slides more than
0.25 m or the physics diverges. Also printed: the median slope under the placements (``np.gradient``
of the heights). Hound, for comparison, with its own controller's zero command.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.data.labels import roll_pitch
from vamos_sim.robots import DefaultPosePD, LocomotionState, get_robot
from vamos_sim.robots.spot import make_spot_controller
from vamos_sim.sim import build_scene, initial_qpos, make_initial_state, simulate
from vamos_sim.terrain import generate, kinds


@dataclasses.dataclass
class HoldJoints:
    """A policy that holds the joint angles it first sees (per environment)."""

    control_dt: float = 0.02
    _q: NDArray[np.float64] | None = None

    def reset(self, num_envs: int) -> None:
        self._q = None

    def __call__(self, state: LocomotionState, command: NDArray[np.float64]) -> NDArray[np.float64]:
        if self._q is None:
            self._q = state.joint_pos.copy()
        return self._q.copy()


def fell(tr) -> NDArray[np.bool_]:  # type: ignore[no-untyped-def]
    r, p = roll_pitch(tr.base_quat)
    tilt = np.degrees(np.nanmax(np.maximum(np.abs(r), np.abs(p)), axis=1))
    drop = tr.base_pos[:, 0, 2] - np.nanmin(tr.base_pos[:, :, 2], axis=1)
    last = tr.base_pos[np.arange(len(tr.num_steps)), tr.num_steps, :2]
    slide = np.linalg.norm(last - tr.base_pos[:, 0, :2], axis=1)
    return np.asarray((tilt > 45) | (drop > 0.3) | (slide > 0.25) | ~tr.valid)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--placements", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args()
    load = os.getloadavg()[0]
    print(
        f"# stand_check: {args.placements} placements x {args.seconds} s per kind, terrain seed "
        f"{args.seed}; {platform.machine()}, {os.cpu_count()} cores, load {load:.2f}, "
        f"mujoco {mujoco.__version__}"
    )
    spot = get_robot("spot")
    cols = (
        "tilted + stand-pose PD",
        "tilted + perceptive stand",
        "level + fixed joints",
        "level + perceptive stand",
        "hound",
    )
    print(f"| kind | median slope | {' | '.join(cols)} |")
    print("|---|---|" + "---|" * len(cols))
    for kind in kinds():
        t = generate(kind, seed=args.seed)
        rng = np.random.default_rng(0)
        n = args.placements
        xy = rng.uniform(1.5, np.asarray(t.size) - 1.5, (n, 2))
        yaw = rng.uniform(-np.pi, np.pi, n)
        gy, gx = np.gradient(t.heights.astype(np.float64), t.cell_size)
        rows = np.clip((xy[:, 1] / t.cell_size).astype(int), 0, t.shape[0] - 1)
        cs = np.clip((xy[:, 0] / t.cell_size).astype(int), 0, t.shape[1] - 1)
        slope = float(np.median(np.hypot(gx, gy)[rows, cs]))
        rates = []
        for tilt, make in (
            (1.0, lambda m: make_spot_controller(m, DefaultPosePD())),
            (1.0, spot.make_controller),
            (0.0, lambda m: make_spot_controller(m, HoldJoints())),
            (0.0, spot.make_controller),
        ):
            spec = dataclasses.replace(spot, placement_tilt=tilt)
            m = build_scene(t, spec)
            q = initial_qpos(m, t, spec, xy[:, 0], xy[:, 1], yaw)
            tr = simulate(
                m,
                make_initial_state(m, q),
                make(m),
                np.zeros((n, 2)),
                horizon_s=args.seconds,
                base_body="base",
            )
            rates.append(float(fell(tr).mean()))
        hound = get_robot("hound")
        m = build_scene(t, hound)
        q = initial_qpos(m, t, hound, xy[:, 0], xy[:, 1], yaw)
        tr = simulate(
            m,
            make_initial_state(m, q),
            hound.make_controller(m),
            np.zeros((n, 2)),
            horizon_s=args.seconds,
            base_body="base",
        )
        rates.append(float(fell(tr).mean()))
        print(f"| {kind} | {slope:.2f} | " + " | ".join(f"{r:.0%} fall" for r in rates) + " |")


if __name__ == "__main__":
    main()
