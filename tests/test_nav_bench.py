"""Closed-loop runs with physics: a tiny ``bench`` on the command line, bad input, a goal the
camera can never see (rotate, then time out), the gymnasium face, the PaliGemma adapter as a
proposer. A tiny affordance model is trained here with the project's own training code on a
geometric rule (no shipped model needed)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vamos_sim import cli
from vamos_sim.nav.proposer import PlannerView, ScriptedProposer
from vamos_sim.nav.runner import RunConfig, run_batch
from vamos_sim.nav.scenarios import CELL, Scenario, get_scenario
from vamos_sim.terrain import Terrain, generate


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from vamos_sim.affordance.devdata import geometric_columns
    from vamos_sim.affordance.train import TrainConfig, build_examples, train_on_examples

    terrains = [generate(k, seed=i) for i, k in enumerate(("stairs", "ramp") * 3)]
    cols, ter = geometric_columns(terrains, 150, seed=0)
    cfg = TrainConfig(max_epochs=4, patience=2, hidden=(16,))
    res = train_on_examples(build_examples(cols, ter, cfg.crop), cfg, robot="hound")
    out = tmp_path_factory.mktemp("aff") / "hound"
    res.model.save(out)
    return out


def test_bench_cli_end_to_end_json(tiny_model: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "bench",
        "--scenario",
        "cross-embodiment",
        "--robot",
        "hound",
        "--runs",
        "1",
        "--seed",
        "2",
        "--timeout-s",
        "15",
        "--affordance",
        str(tiny_model),
        "--json",
    ]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out.strip().splitlines()
    doc = json.loads(out[-1])
    assert {"scenario", "robot", "runs", "seed", "with_modulation", "without_modulation"} <= set(
        doc
    )
    assert doc["scenario"] == "cross-embodiment" and doc["runs"] == 1 and doc["seed"] == 2
    for mode in ("with_modulation", "without_modulation"):
        s = doc[mode]
        assert {"success_rate", "interventions", "timeouts", "choices"} <= set(s)
        assert 0.0 <= s["success_rate"] <= 1.0 and sum(s["choices"].values()) == 1
    assert any("with_modulation" in line for line in out[:-1])  # the table is printed too


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenario", "nope"], "valid scenarios: cross-embodiment"),
        (["--scenario", "cross-embodiment", "--robot", "cat"], "valid robots"),
        (["--scenario", "cross-embodiment", "--runs", "0"], "--runs must be"),
        (["--all"], "--out"),
        ([], "give one of --scenario"),
        (["--scenario", "cross-embodiment", "--affordance", "/nonexistent/m"], "train-affordance"),
    ],
)
def test_bench_bad_input(args: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["bench", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


class _Flat:
    """Affordance stand-in (tests only): everything is traversable."""

    def score(self, heights, cell_size, points, headings):  # type: ignore[no-untyped-def]
        return np.ones(len(points))


def test_a_goal_never_in_view_rotates_then_times_out() -> None:
    h = np.zeros((120, 160), dtype=np.float32)
    x = (np.arange(160) + 0.5) * CELL
    y = (np.arange(120) + 0.5) * CELL
    pillar = (np.abs(x[None, :] - 5.0) < 0.15) & (np.abs(y[:, None] - 3.0) < 0.15)
    h[pillar] = 5.0  # the goal on a 5 m pillar 3 m ahead: always above the image
    sc = Scenario(
        name="unseen",
        seed=0,
        terrain=Terrain(h, CELL),
        start=(2.0, 3.0, 0.0),
        goal=(5.0, 3.0),
        goal_tolerance_m=0.5,
    )
    for robot in ("hound", "spot"):
        cfg = RunConfig(runs=1, seed=0, modes=("with",), timeout_s=3.0)
        (res,) = run_batch(sc, robot, ScriptedProposer(), _Flat(), cfg)
        assert res.cause == "timeout" and res.plans == 0 and not res.success, (robot, res.events)
        assert res.time_s == pytest.approx(3.0, abs=0.05)


def test_same_seeds_give_the_same_runs() -> None:
    sc = get_scenario("cross-embodiment", 0)
    cfg = RunConfig(runs=2, seed=5, timeout_s=4.0)
    a = run_batch(sc, "hound", ScriptedProposer(), _Flat(), cfg)
    b = run_batch(sc, "hound", ScriptedProposer(), _Flat(), cfg)
    assert [r.path for r in a] == [r.path for r in b]
    # Same run index, same start in both modes.
    assert a[0].path[0] == a[2].path[0] and a[1].path[0] == a[3].path[0]


def test_gymnasium_check_env_and_an_episode() -> None:
    gym = pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    import vamos_sim.nav.envs as envs

    assert "vamos_sim/CrossEmbodiment-Hound-v0" in envs.env_ids()
    env = gym.make("vamos_sim/CrossEmbodiment-Hound-v0", timeout_s=40.0)
    check_env(env.unwrapped, skip_render_check=True)
    # Seed 2's first candidates take the ramp (the runner-vs-env test of test_nav_episode.py
    # shows bench agreeing): Hound reaches the goal, rewarded 1.
    obs, info = env.reset(seed=2)
    assert env.observation_space.contains(obs) and info["outcome"] == "plan"
    assert obs["candidate_mask"].sum() >= 1
    done, steps, reward = False, 0, 0.0
    while not done and steps < 60:
        obs, reward, term, trunc, info = env.step(0)
        done, steps = term or trunc, steps + 1
    assert done and info["outcome"] == "goal" and reward == 1.0, info
    env.close()


def test_paligemma_adapter_is_a_proposer(tmp_path: Path) -> None:
    pytest.importorskip("transformers")
    from vamos_sim.nav.proposer import PaliGemmaProposer
    from vamos_sim.planner._tiny_paligemma import write_tiny_paligemma
    from vamos_sim.planner.paligemma import PaliGemmaPlanner

    planner = PaliGemmaPlanner.from_pretrained(write_tiny_paligemma(tmp_path / "tiny"))
    prop = PaliGemmaProposer(planner, num_samples=2)
    prop._tried = True  # no offscreen rendering in the test: a grey image
    from vamos_sim.nav.sensing import camera_rig
    from vamos_sim.planner import pose_on_terrain

    sc = get_scenario("cross-embodiment", 0)
    rig = camera_rig("hound")
    pose = pose_on_terrain(sc.terrain, *sc.start, tilt=False)
    view = PlannerView(
        rig=rig,
        pose=pose,
        goal_world=sc.goal,
        goal_pixel=np.array([112.0, 60.0]),
        terrain=sc.terrain,
        routes=sc.routes,
    )
    out = prop.propose(view, np.random.default_rng(0))
    assert len(out.labels) == len(out.pixel_paths)
    for p in out.pixel_paths:  # random weights: any number of paths, each (k, 2) pixels
        assert p.ndim == 2 and p.shape[1] == 2


def test_report_writes_tables_and_figures_and_refuses_other_outputs(
    tiny_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vamos_sim.nav.report import write_report
    from vamos_sim.outputs import read_manifest

    out = tmp_path / "rep"
    which = (("cross-embodiment", "hound"), ("cross-embodiment", "spot"))
    res = write_report(
        out,
        runs=1,
        seed=0,
        force=False,
        timeout_s=5.0,
        which=which,
        affordances={"hound": str(tiny_model), "spot": str(tmp_path / "missing")},
    )
    assert "with_modulation" in res["cross-embodiment/hound"]
    assert "train-affordance" in res["cross-embodiment/spot"]["error"]
    text = (out / "report.md").read_text()
    assert "| cross-embodiment | hound | with |" in text and "not run" in text
    # The paper's Table 1 layout: a row per course, SR / NI / T per robot and mode.
    assert "## Table 1 layout" in text
    table1 = text.split("## Table 1 layout", 1)[1].splitlines()
    row = next(x for x in table1 if x.startswith("| cross-embodiment | "))
    s = res["cross-embodiment/hound"]["with_modulation"]
    assert f"{s['success_rate']:.0%} / " in row and row.count(" - ") >= 2  # Spot not run
    assert (out / "paths_cross-embodiment_hound.png").read_bytes()[:4] == b"\x89PNG"
    m = read_manifest(out)
    assert m is not None and m["format"] == "vamos-sim nav report" and m["complete"]
    # --all refuses a directory of another kind, and a file, before running anything.
    other = tmp_path / "other"
    other.mkdir()
    (other / "mine.txt").write_text("x")
    afile = tmp_path / "f.txt"
    afile.write_text("y")
    for target in (other, afile):
        assert cli.main(["bench", "--all", "--out", str(target), "--force"]) == 2
        assert "Traceback" not in capsys.readouterr().err
    assert (other / "mine.txt").read_text() == "x" and afile.read_text() == "y"


def test_bench_all_reuses_what_is_done_and_names_what_changed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from vamos_sim.nav import report

    pairs = (("cross-embodiment", "hound"), ("obstacle-filter", "hound"))
    monkeypatch.setattr(report, "ALL", pairs)
    real, ran, interrupt = report.bench_one, [], True

    def counted(scenario: str, robot: str, **kw: object) -> object:
        assert (scenario, robot) in pairs
        ran.append(scenario)
        if len(ran) == 2 and interrupt:
            raise KeyboardInterrupt  # Ctrl-C during the second pair
        return real(scenario, robot, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(report, "bench_one", counted)
    out = tmp_path / "rep"
    argv = ["bench", "--all", "--out", str(out), "--runs", "1", "--timeout-s", "5"]
    assert cli.main(argv) == 130 and ran == ["cross-embodiment", "obstacle-filter"]
    interrupt, ran[:] = False, []
    assert cli.main(argv) == 0 and ran == ["obstacle-filter"]  # the first pair is reused
    text = (out / "report.md").read_text()
    assert cli.main(argv) == 0 and ran == ["obstacle-filter"]  # finished: nothing runs again
    assert (out / "report.md").read_text() == text
    capsys.readouterr()
    assert cli.main([*argv, "--runs", "2"]) == 2
    err = capsys.readouterr().err
    assert "(runs: 1 -> 2)" in err and "--force" in err, err
