"""The example plugin robot (``examples/jackal_plugin``): its size and mass, its physics on steps,
ramps and walls (numbers, as ``test_robots.py`` checks the built-ins'), its controller, and the
whole chain (collect -> train-affordance -> bench against Hound and Spot) on a tiny set, with the
plugin registered through its entry point."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from _plugins import jackal_registered
from _robot_sim import drive

from vamos_sim import cli
from vamos_sim.robots import RobotSpec, get_robot
from vamos_sim.robots.frames import yaw_of
from vamos_sim.sim import build_scene, initial_qpos
from vamos_sim.terrain import Terrain


@pytest.fixture(scope="module")
def jackal(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RobotSpec]:
    with jackal_registered(tmp_path_factory.mktemp("plugin")):
        yield get_robot("jackal")


def _flat(size_m: float = 12.0, cell: float = 0.1) -> Terrain:
    n = round(size_m / cell)
    return Terrain(np.zeros((n, n), dtype=np.float32), cell)


def _profile(kind: str, value: float) -> Terrain:
    """12 m x 3 m at 0.05 m cells: flat, then from x = 5 m a step / wall of ``value`` metres or
    a ramp of grade ``value`` (rising 4 * value in all)."""
    xs = (np.arange(240) + 0.5) * 0.05
    if kind == "step":
        h = np.where(xs >= 5.0, value, 0.0)
    else:
        h = np.clip((xs - 5.0) * value, 0.0, 4.0 * value)
    return Terrain(np.tile(h, (60, 1)).astype(np.float32), 0.05)


def test_size_mass_and_geometry(jackal: RobotSpec) -> None:
    """Clearpath Jackal J100 figures: 0.508 x 0.430 x 0.250 m, 17 kg, wheelbase 0.262 m, track
    0.376 m, wheels 0.196 m across, ground clearance ~0.065 m (README of the plugin)."""
    m = mujoco.MjModel.from_xml_path(str(jackal.mjcf_path))
    assert m.body_subtreemass[1] == pytest.approx(17.0, abs=0.5)
    d = mujoco.MjData(m)
    d.qpos[:3] = [0.0, 0.0, jackal.rest_height]
    mujoco.mj_kinematics(m, d)
    chassis = [m.geom(g).id for g in ("chassis", "front_bumper", "rear_bumper")]
    lo = np.min([d.geom_xpos[g] - m.geom_size[g] for g in chassis], axis=0)
    hi = np.max([d.geom_xpos[g] + m.geom_size[g] for g in chassis], axis=0)
    assert hi[0] - lo[0] == pytest.approx(0.508, abs=0.01)  # bumper to bumper
    assert lo[2] == pytest.approx(0.065, abs=0.003)  # the belly's ground clearance
    assert hi[2] == pytest.approx(0.25, abs=0.01)
    wheels = [m.geom(f"{c}_wheel").id for c in ("front_left", "front_right", "rear_left")]
    r = m.geom_size[wheels[0], 0]
    assert 2 * r == pytest.approx(0.196, abs=0.002)
    assert d.geom_xpos[wheels[0], 0] - d.geom_xpos[wheels[2], 0] == pytest.approx(0.262)
    assert d.geom_xpos[wheels[0], 1] - d.geom_xpos[wheels[1], 1] == pytest.approx(0.376)
    # Sphere wheels (vamos-sim places robots by their spheres): over the tyres the collision
    # width is track + 2 r = 0.572 m against the real 0.43 m; the chassis is 0.30 m wide.
    assert hi[1] - lo[1] == pytest.approx(0.30, abs=0.01)


@pytest.mark.parametrize(
    ("kind", "value", "passes"),
    [
        ("step", 0.04, True),  # a low kerb: under the 0.065 m belly, the wheel climbs it
        ("step", 0.08, False),  # above the belly and bumpers: stopped at the bumper
        ("step", 0.12, False),
        ("step", 0.6, False),  # a tall wall
        ("ramp", 0.15, True),
        ("ramp", 0.3, True),
    ],
)
def test_steps_ramps_and_walls(jackal: RobotSpec, kind: str, value: float, passes: bool) -> None:
    """Straight-line mode at the command speed from 1.5 m before the feature (measured numbers
    in the plugin's README): a kerb of 0.04 m is climbed, a step above the 0.065 m belly
    (0.08, 0.12 m) or a wall stops the robot at its front bumper, ramps of 0.15 and 0.3 are
    climbed."""
    t = _profile(kind, value)
    m = build_scene(t, jackal)
    q0 = initial_qpos(m, t, jackal, [3.5], [1.5], [0.0])
    ctrl = jackal.make_controller(m)
    ctrl.reset(q0, np.array([[jackal.command_speed, 0.0]]))
    times, qs, vs = drive(m, ctrl, q0, 8.0)
    progress = vs[times >= 0.5, 0, 0] / jackal.command_speed  # the wall-termination ratio
    if passes:
        assert progress.min() > 0.3
        top = 4 * value if kind == "ramp" else value
        assert qs[-1, 0, 0] > 10.0 and qs[-1, 0, 2] == pytest.approx(
            top + jackal.rest_height, abs=0.01
        )
    else:
        assert progress[-50:].max() < 0.1
        # Stopped with the front bumper (0.254 m ahead of the base) at the riser.
        assert qs[-1, 0, 0] + 0.254 == pytest.approx(5.0, abs=0.03)


def test_turns_in_place_and_follows_a_circle(jackal: RobotSpec) -> None:
    """Skid-steer: the driver's rotate turns on the spot (no drift); pure pursuit follows a
    2 m-radius circle within 5 cm and stops at its end."""
    t = _flat()
    m = build_scene(t, jackal)
    q0 = initial_qpos(m, t, jackal, [6.0], [6.0], [0.0])
    drv = jackal.make_driver(m, jackal)  # type: ignore[misc]
    d = mujoco.MjData(m)
    d.qpos[:] = q0[0]
    drv.reset(d.qpos.copy())
    drv.command(d.qpos.copy(), "rotate", turn=-1.0)
    yaws = []
    for _ in range(150):
        d.ctrl[:] = drv(d.qpos.copy(), d.qvel.copy())
        mujoco.mj_step(m, d, 4)
        yaws.append(float(yaw_of(d.qpos[3:7].copy())))
    rate = (np.unwrap(yaws)[-1] - np.unwrap(yaws)[50]) / 2.0
    assert -1.2 < rate < -0.5  # clockwise, rad/s (skid slip: below the commanded 1.2)
    assert np.hypot(d.qpos[0] - 6.0, d.qpos[1] - 6.0) < 0.02
    th = np.linspace(0.0, 2.0 * np.pi, 60)
    wp = np.stack([6.0 + 2.0 * np.sin(th), 4.0 + 2.0 * np.cos(th)], axis=1)
    ctrl: Any = jackal.make_controller(m)  # the plugin's UnicycleController
    ctrl.reset_path(q0, wp[None], 1.0)
    times, qs, _ = drive(m, ctrl, q0, 16.0)
    radius = np.hypot(qs[:, 0, 0] - 6.0, qs[:, 0, 1] - 4.0)
    assert np.abs(radius[times > 2.0] - 2.0).max() < 0.05
    assert np.hypot(*(qs[-1, 0, :2] - wp[-1])) < 0.15


def test_chain_collect_train_bench_against_hound_and_spot(
    jackal: RobotSpec, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The plugin's README on a tiny set: a terrain set, a Jackal data set, a Jackal affordance
    model, and the cross-embodiment scene run by the Jackal with it, by Hound with its shipped
    model and by Spot (with a tiny model trained here on a geometric rule: collecting Spot's
    own data is too slow for a unit test)."""
    from vamos_sim.affordance.devdata import geometric_columns
    from vamos_sim.affordance.train import TrainConfig, build_examples, train_on_examples
    from vamos_sim.terrain import TerrainSetConfig, generate, generate_set

    terrains, data, model = tmp_path / "t", tmp_path / "d", tmp_path / "m"
    generate_set(
        TerrainSetConfig(
            out=terrains, count=4, seed=3, cell_size=0.1, kinds=("stairs", "ramp"), workers=1,
            progress=False,
        )
    )  # fmt: skip
    argv = ["--robot", "jackal", "--terrains", str(terrains), "--out", str(data)]
    assert cli.main(["collect", *argv, "--per-terrain", "24", "--workers", "1"]) == 0
    manifest = json.loads((data / "manifest.json").read_text())
    assert manifest["robot"] == "jackal" and manifest["rows_done"] == 96
    assert manifest["controller"]["name"] == "vamos_sim_jackal.controller.make_controller"
    train = ["--max-epochs", "60", "--hidden", "16", "--no-compare"]
    assert cli.main(["train-affordance", "--robot", "jackal", "--data", str(data), "--out",
                     str(model), *train]) == 0  # fmt: skip
    assert json.loads((model / "manifest.json").read_text())["robot"] == "jackal"
    # A Jackal model is refused as another robot's.
    assert cli.main(["bench", "--scenario", "cross-embodiment", "--robot", "hound",
                     "--affordance", str(model), "--runs", "1"]) == 2  # fmt: skip
    assert "robot 'jackal', not 'hound'" in capsys.readouterr().err

    spot_model = tmp_path / "spot_model"
    cols, ter = geometric_columns([generate(k, seed=i) for i, k in enumerate(("stairs", "ramp"))],
                                  120, seed=0)  # fmt: skip
    cfg = TrainConfig(max_epochs=2, patience=1, hidden=(16,))
    train_on_examples(build_examples(cols, ter, cfg.crop), cfg, robot="spot").model.save(spot_model)

    capsys.readouterr()
    results = {}
    for robot, aff in (("jackal", str(model)), ("hound", None), ("spot", str(spot_model))):
        args = ["bench", "--scenario", "cross-embodiment", "--robot", robot, "--runs", "1"]
        args += ["--timeout-s", "6", "--json", *(["--affordance", aff] if aff else [])]
        assert cli.main(args) == 0, robot
        results[robot] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for robot, doc in results.items():
        assert doc["robot"] == robot and doc["runs"] == 1
        assert set(doc["with_modulation"]["causes"]) <= {"goal", "timeout", "fall", "stuck"}
    # Re-ranked by their models, the two wheeled robots take the ramp at every planning step and
    # drive onto it; the planner's first candidate (without modulation) is the stairs.
    for robot in ("jackal", "hound"):
        with_, without = results[robot]["with_modulation"], results[robot]["without_modulation"]
        assert set(with_["chosen_routes"]) == {"ramp"} and with_["choices"] == {"ramp": 1}, robot
        assert set(without["chosen_routes"]) == {"stairs"}, robot
