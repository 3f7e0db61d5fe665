"""Spot-proxy trot (``vamos_sim.robots.gait``) through ``label_rollouts``: labels per terrain.

Part 1, speed tracking: ``--count`` robots on flat ground (0.05 m cells) for 10 s at 0.5 and
1.0 m/s, facing the command ("forward") or at a random angle to it ("any direction"); the speed
along the command over 1..10 s as a fraction of the command, and the largest roll / pitch.

Part 2, labels: ``--count`` rollouts per terrain, as ``label_rollouts`` makes them (seed 0, no
yaw jitter: make_scene, Scene.initial_qpos, label_states), for the perceptive trot (the registry
default, ``make_trot_controller``) and the blind one (``make_blind_trot_controller``) in the same
run, next to the default-pose PD baseline (a robot that only stands: every rollout a wall at
0.5 s): success rate and termination causes. Terrains: flat ground, a 0.6 m wall, steps of 0.1 /
0.15 m, ramps of slope 0.2 / 0.3 (all 8 x 8 m, the feature at x = 2.5 m across the terrain, starts
at x = 1 m, headings within +-0.5 rad of +x, and the steps also straight at +x), the ``stairs``
generator at rise 0.15 m (seed 0: 0.4 m treads from x = 2 m; starts on the bottom flat at
x = 1 m heading +x or within +-0.5 rad of it, starts on the staircase x in [3, 7] m at
uniformly random headings, and starts on the top flat at x = 9 m heading down, within +-0.5 rad
of -x), the same at rises 0.1 and 0.05 m (bottom starts, +-0.5 rad), and ``mounds`` terrains
at the paper default (random starts and headings, 8 per terrain).

    .venv/bin/python scripts/gait_check.py --count 64
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time

import numpy as np

from vamos_sim.data.labels import LabelConfig
from vamos_sim.data.rollouts import RolloutLabels, label_states
from vamos_sim.robots import DefaultPosePD, get_robot
from vamos_sim.robots.frames import rotate_inverse
from vamos_sim.robots.gait import make_blind_trot_controller, make_trot_controller, roll_pitch
from vamos_sim.robots.spot import make_spot_controller
from vamos_sim.sim.engine import make_initial_state, simulate
from vamos_sim.sim.scene import build_scene, initial_qpos, make_scene
from vamos_sim.terrain import Terrain, generate

SIZE, CELL, AT_X = 8.0, 0.05, 2.5


def profile(kind: str, value: float) -> Terrain:
    """8 x 8 m terrain, flat before ``AT_X``; then a step / wall of ``value`` m or a ramp."""
    n = round(SIZE / CELL)
    xs = (np.arange(n) + 0.5) * CELL
    if kind == "ramp":
        h = value * np.clip(xs - AT_X, 0.0, None)
    else:
        h = np.where(xs >= AT_X, value, 0.0)
    return Terrain(np.tile(h.astype(np.float32), (n, 1)), CELL)


def summary(lab: RolloutLabels) -> str:
    causes = {c: int((lab.cause == c).sum()) for c in ("timeout", "wall", "fall", "invalid")}
    cells = " ".join(f"{k} {v:2d}" for k, v in causes.items())
    return (
        f"success {lab.success.mean():5.2f} | {cells} | mean distance {lab.distance_m.mean():.2f} m"
    )


CONTROLLERS = {
    "perceptive": make_trot_controller,
    "blind": make_blind_trot_controller,
    "PD stand": lambda m: make_spot_controller(m, DefaultPosePD()),
}


def rollouts(
    terrain: Terrain, starts: np.ndarray, headings: np.ndarray, controller: str = "perceptive"
) -> RolloutLabels:
    """``label_rollouts("spot", ...)`` (seed 0, no jitter) with the named controller."""
    spec = dataclasses.replace(get_robot("spot"), make_controller=CONTROLLERS[controller])
    scene = make_scene(terrain, spec)
    qpos = scene.initial_qpos(starts[:, 0], starts[:, 1], headings)
    cmd = spec.command_speed * np.column_stack([np.cos(headings), np.sin(headings)])
    return label_states(scene, np.asarray(qpos).reshape(len(starts), -1), cmd, config=LabelConfig())


def speed_check(n: int, rng: np.random.Generator) -> None:
    spec = get_robot("spot")
    size = 24.0
    ter = Terrain(np.zeros((round(size / CELL),) * 2, np.float32), CELL)
    model = build_scene(ter, spec)
    for speed in (0.5, 1.0):
        for name, spread in (("forward", 0.0), ("any direction", np.pi)):
            yaw = rng.uniform(-np.pi, np.pi, n)
            heading = yaw + rng.uniform(-spread, spread, n)
            qpos = initial_qpos(model, ter, spec, np.full(n, size / 2), np.full(n, size / 2), yaw)
            cmd = speed * np.column_stack([np.cos(heading), np.sin(heading)])
            t0 = time.perf_counter()
            tr = simulate(
                model,
                make_initial_state(model, qpos),
                spec.make_controller(model),
                cmd,
                horizon_s=10.0,
                base_body="base",
            )
            k1 = round(1.0 / tr.control_dt)
            d = tr.base_pos[:, -1, :2] - tr.base_pos[:, k1, :2]
            ratio = np.einsum("ni,ni->n", d, cmd) / speed**2 / 9.0
            quat = tr.base_quat.reshape(-1, 4)
            g = rotate_inverse(quat, np.tile([0.0, 0.0, -1.0], (len(quat), 1)))
            tilt = np.degrees(np.abs(roll_pitch(g))).max(axis=1).reshape(n, -1).max(axis=1)
            print(
                f"flat {speed:.1f} m/s {name:14s} speed/command min {ratio.min():.2f} median "
                f"{np.median(ratio):.2f} max {ratio.max():.2f} | within 20 %: "
                f"{np.mean(np.abs(ratio - 1) < 0.2):.2f} | fell (tilt > 45 deg): "
                f"{int((tilt > 45).sum())} | max tilt {tilt.max():.1f} deg | "
                f"{time.perf_counter() - t0:.1f} s"
            )


def label_check(n: int, rng: np.random.Generator, seed: int) -> None:
    starts = np.column_stack([np.full(n, 1.0), rng.uniform(1.5, 6.5, n)])
    headings = rng.uniform(-0.5, 0.5, n)
    straight = np.zeros(n)
    stairs = generate("stairs", seed=seed, step_rise=(0.15, 0.15), direction="+x")
    st_starts = np.column_stack([np.full(n, 1.0), rng.uniform(1.5, 8.5, n)])
    on_stairs = np.column_stack([rng.uniform(3.0, 7.0, n), rng.uniform(1.5, 8.5, n)])
    any_heading = rng.uniform(-np.pi, np.pi, n)
    down_starts = np.column_stack([np.full(n, 9.0), rng.uniform(1.5, 8.5, n)])
    down_headings = np.pi + rng.uniform(-0.5, 0.5, n)
    stairs_10 = generate("stairs", seed=seed, step_rise=(0.1, 0.1), direction="+x")
    stairs_05 = generate("stairs", seed=seed, step_rise=(0.05, 0.05), direction="+x")
    cases = [
        ("flat", profile("step", 0.0), starts, headings),
        ("wall 0.6 m", profile("step", 0.6), starts, headings),
        ("step 0.1 m", profile("step", 0.1), starts, headings),
        ("step 0.1 m, +x", profile("step", 0.1), starts, straight),
        ("step 0.15 m", profile("step", 0.15), starts, headings),
        ("step 0.15 m, +x", profile("step", 0.15), starts, straight),
        ("stairs 0.15 m", stairs, st_starts, headings),
        ("stairs 0.15 m, +x", stairs, st_starts, straight),
        ("stairs 0.15 m, on, any dir", stairs, on_stairs, any_heading),
        ("stairs 0.15 m, down", stairs, down_starts, down_headings),
        ("stairs 0.1 m", stairs_10, st_starts, headings),
        ("stairs 0.05 m", stairs_05, st_starts, headings),
        ("ramp 0.2", profile("ramp", 0.2), starts, headings),
        ("ramp 0.3", profile("ramp", 0.3), starts, headings),
    ]
    base = rollouts(cases[0][1], starts, headings, "PD stand")
    print(f"{'flat, DefaultPosePD baseline':38s} {summary(base)}")
    for name, ter, s, h in cases:
        for ctl in ("blind", "perceptive"):
            t0 = time.perf_counter()
            lab = rollouts(ter, s, h, ctl)
            print(f"{name + ', ' + ctl:38s} {summary(lab)} | {time.perf_counter() - t0:.1f} s")
    per = 8
    mounds = []
    for k in range((n + per - 1) // per):
        ter = generate("mounds", seed=seed + k)
        sx, sy = ter.size
        m = min(per, n - k * per)
        s = np.column_stack([rng.uniform(1.5, sx - 1.5, m), rng.uniform(1.5, sy - 1.5, m)])
        mounds.append((ter, s, rng.uniform(-np.pi, np.pi, m)))
    for ctl in ("blind", "perceptive"):
        t0 = time.perf_counter()
        labs = [rollouts(ter, s, h, ctl) for ter, s, h in mounds]
        succ = np.concatenate([lab.success for lab in labs])
        cause = np.concatenate([lab.cause for lab in labs])
        cells = " ".join(
            f"{c} {int((cause == c).sum()):2d}" for c in ("timeout", "wall", "fall", "invalid")
        )
        print(
            f"{'mounds (paper default), ' + ctl:38s} success {succ.mean():5.2f} | {cells} | "
            f"{time.perf_counter() - t0:.1f} s"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=32, help="rollouts per terrain")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    n = args.count
    print(
        f"machine: {platform.node()} {platform.processor() or platform.machine()}, "
        f"{n} rollouts per terrain, horizon {LabelConfig().horizon_s} s, command 1.0 m/s"
    )
    speed_check(n, rng)
    label_check(n, rng, args.seed)


if __name__ == "__main__":
    main()
