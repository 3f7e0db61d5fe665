"""The affordance probe suite (``vamos_sim.affordance.probes``, ``vamos-sim affordance-probe``):
the scenes and probe geometry by hand, the report's rules on made-up probes, two physical
properties with both robots' rollouts, and the command on a tiny probe set."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vamos_sim import cli
from vamos_sim.affordance import AffordanceModel, CropConfig
from vamos_sim.affordance import _probe_scenes as ps
from vamos_sim.affordance._net import AffordanceNet
from vamos_sim.affordance.probes import (
    ProbeSuite,
    _probe,
    monotonicity,
    outcome,
    probe_geometry,
    run_probes,
    summarise,
)
from vamos_sim.errors import ConfigError
from vamos_sim.outputs import read_manifest
from vamos_sim.terrain import kinds


def _constant_model(out: Path, robot: str, logit: float = 5.0) -> Path:
    """A model of ``robot`` that scores every query sigmoid(``logit``) (0.993 by default):
    the tests of the suite's truth and of the command need no shipped model."""
    crop = CropConfig()
    net = AffordanceNet.from_arrays(
        {"w0": np.zeros((1, 2 * crop.n_samples), np.float32), "b0": np.array([logit], np.float32)}
    )
    return AffordanceModel(net, crop, robot=robot).save(out)


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    root = tmp_path_factory.mktemp("models")
    return {r: str(_constant_model(root / r, r)) for r in ("hound", "spot")}


def test_scenes_are_one_feature_each_and_no_generator_kind() -> None:
    assert ps.families() == (
        "flat", "step_up", "ledge_down", "box", "wall", "ditch", "slope_up", "slope_down",
        "slope_across", "stairs_up", "stairs_down",
    )  # fmt: skip
    assert len(ps.FEATURES) == 45 and not set(ps.families()) & set(kinds())
    x = (np.arange(160) + 0.5) * 0.05  # cell centres of a tile, metres
    before, past = x < ps.FACE_X, x >= ps.FACE_X
    step = ps.scene("step_up_0.15").heights
    assert step.shape == (160, 160) and ps.scene("flat").heights.max() == 0.0
    np.testing.assert_allclose(step[:, before], 0.0)
    np.testing.assert_allclose(step[:, past], 0.15)
    ledge = ps.scene("ledge_down_0.20").heights
    np.testing.assert_allclose(ledge[:, before], 0.2)
    np.testing.assert_allclose(ledge[:, past], 0.0)
    wall = ps.scene("wall").heights[0]
    assert set(np.round(x[wall > 0], 3)) == {3.825, 3.875, 3.925, 3.975, 4.025, 4.075}
    assert wall.max() == pytest.approx(0.6)
    ditch = ps.scene("ditch_0.4").heights[0]
    assert np.count_nonzero(ditch) == 8 and ditch.min() == pytest.approx(-0.3)
    stairs = ps.scene("stairs_up_0.10").heights[0]
    assert np.allclose(np.unique(np.round(stairs, 4)), 0.1 * np.arange(11))
    down = ps.scene("stairs_down_0.10").heights[0]
    assert down[0] == pytest.approx(1.0) and down[-1] == pytest.approx(0.0)
    across = ps.scene("slope_across_0.2").heights
    row = int(ps.CROSS_Y / 0.05)  # the path's row stays level; the ground tilts across it
    assert np.abs(across[row]).max() < 0.01 and across[-1, -1] == pytest.approx(0.2 * 3.975, 1e-3)
    assert ps.family("step_up_0.15") == "step_up" and ps.family("wall") == "wall"


def test_probe_geometry_hand_worked() -> None:
    starts, centre, path = probe_geometry(1.0, 0.0, 5, 0.02)
    np.testing.assert_allclose(centre, [ps.FACE_X - 1.0, ps.CROSS_Y])
    assert path == pytest.approx(1.0)
    np.testing.assert_allclose(starts[:, 0], ps.FACE_X - 1.0)
    np.testing.assert_allclose(starts[:, 1], ps.CROSS_Y + np.array([-0.04, -0.02, 0, 0.02, 0.04]))
    starts, centre, path = probe_geometry(1.0, 45.0, 3, 0.02)
    np.testing.assert_allclose(centre, [ps.FACE_X - 1.0, ps.CROSS_Y - 1.0])
    assert path == pytest.approx(math.sqrt(2.0))
    # Spread across the heading: perpendicular to (1, 1), centred on the probe.
    np.testing.assert_allclose((starts - centre) @ np.array([1.0, 1.0]), 0.0, atol=1e-12)
    np.testing.assert_allclose(starts.mean(axis=0), centre)


def _p(feature: str, d: float, score: float, causes: list[str], heading: float = 0.0) -> Any:
    cause = np.array(causes)
    return _probe(feature, d, heading, d, 3.0, score, outcome(cause == "timeout", cause), 5)


def test_probe_status_and_agreement_rules() -> None:
    ok = _p("flat", 1.0, 0.9, ["timeout"] * 5)
    assert (ok["status"], ok["agree"], ok["truth"]) == ("scored", True, 1.0)
    wrong = _p("step_up_0.15", 1.0, 0.95, ["wall"] * 4 + ["timeout"])
    assert (wrong["status"], wrong["agree"], wrong["truth"]) == ("scored", False, 0.2)
    split = _p("step_up_0.15", 1.0, 0.5, ["wall"] * 2 + ["timeout"] * 3)
    assert (split["status"], split["agree"]) == ("borderline", None)  # 0.6 in [0.3, 0.7]
    gone = _p("flat", 1.0, 0.9, ["off_map"] * 3 + ["timeout"] * 2)
    assert (gone["status"], gone["labelled"]) == ("unlabelled", 2)
    low = _p("wall", 0.3, 0.1, ["wall"] * 5)
    assert low["agree"] is True and low["causes"] == {"wall": 5}
    five = np.array(["timeout"] * 5)
    far = _probe("flat", 3.0, 45.0, 3.0 / math.cos(math.radians(45)), 3.0, 0.9,
                 outcome(five == "timeout", five), 5)  # fmt: skip
    s = summarise([ok, wrong, split, gone, low, far], reach_m=3.0)
    assert s["overall"] == {
        "probes": 4, "agree": 3, "agreement": 0.75, "borderline": 1, "unlabelled": 1
    }  # fmt: skip
    assert s["by_family"]["step_up"]["probes"] == 1 and s["by_family"]["step_up"]["agree"] == 0
    assert s["by_distance"]["beyond_reach"]["probes"] == 1 and "3.0" not in s["by_distance"]
    assert [f["feature"] for f in s["failures"]] == ["step_up_0.15"]
    assert s["steps_up_0.10_0.30_from_0.5_2m"]["probes"] == 1


def test_monotonicity_finds_a_score_that_falls_with_distance() -> None:
    scores = [0.28, 0.007, 0.95, 0.96, 0.56]  # issue 26: Hound before a 0.10 m box step
    probes = [_p("step_up_0.10", d, s, ["wall"] * 5) for d, s in
              zip([0.3, 0.6, 1.0, 1.5, 2.0], scores, strict=True)]  # fmt: skip
    probes += [_p("wall", d, s, ["wall"] * 5) for d, s in [(0.3, 0.0), (1.0, 0.05), (2.0, 0.1)]]
    m = monotonicity(probes)
    assert (m["series"], m["monotone"]) == (2, 1)
    assert m["broken"][0]["feature"] == "step_up_0.10" and m["broken"][0]["values"] == scores
    assert monotonicity(probes, "truth")["monotone"] == 2


def test_bad_suites_are_refused_naming_the_field() -> None:
    with pytest.raises(ConfigError, match="distances_m"):
        ProbeSuite(distances_m=(0.0,))
    with pytest.raises(ConfigError, match="headings_deg"):
        ProbeSuite(headings_deg=(90.0,))
    with pytest.raises(ConfigError, match="starts"):
        ProbeSuite(starts=0)
    with pytest.raises(ConfigError, match="lava"):
        ProbeSuite(features=("lava",))
    assert ProbeSuite(features=("wall", "step_up")).feature_names()[:2] == [
        "step_up_0.05", "step_up_0.10"
    ]  # fmt: skip


@pytest.mark.parametrize("robot", ["hound", "spot"])
def test_flat_ground_succeeds_and_a_wall_at_0_3_m_fails(robot: str, models: dict[str, str]) -> None:
    suite = ProbeSuite(features=("flat", "wall"), distances_m=(0.3,), headings_deg=(0.0,))
    report = run_probes(robot, suite, affordance=models[robot])
    flat, wall = report.probes
    assert (flat["agree"], wall["agree"]) == (True, False)  # the model says yes everywhere
    assert flat["feature"] == "flat" and flat["truth"] == 1.0 and flat["status"] == "scored"
    assert wall["feature"] == "wall" and wall["truth"] == 0.0 and wall["labelled"] == 5
    assert report.timings["rollouts_n"] == 10


TINY = ["--features", "flat", "step_up_0.15", "--distances-m", "0.6", "1.5"]
TINY += ["--headings-deg", "0", "--starts", "5"]


def test_command_on_a_tiny_probe_set(
    tmp_path: Path, models: dict[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "probe"
    argv = ["affordance-probe", "--robot", "hound", "--affordance", models["hound"], *TINY]
    argv += ["--json", "--out", str(out)]
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    last = json.loads(text.strip().splitlines()[-1])
    assert set(last) == {"robot", "probes", "agree", "agreement", "by_feature"}
    assert last["robot"] == "hound" and last["probes"] == 4
    assert set(last["by_feature"]) == {"flat", "step_up"}
    assert last["by_feature"]["flat"]["agree"] == 2  # flat ground: rollouts and model succeed
    # Hound stalls at a 0.15 m step from 0.6 m and 1.5 m (every rollout): the model, 0.99
    # everywhere, disagrees, and the report lists both.
    assert last["by_feature"]["step_up"]["agree"] == 0 and last["agree"] == 2
    assert text.count("step_up_0.15 ") == 2
    assert "disagreements" in text and "monotone in distance" in text
    m = read_manifest(out)
    assert m is not None and m["format"] == "vamos-sim affordance probe" and m["complete"]
    report = json.loads((out / "report.json").read_text())
    assert len(report["probes"]) == 4 and (out / "probes.png").stat().st_size > 10_000
    # Other settings into the same --out: refused without --force, before any rollout.
    assert cli.main([*argv[:-3], "--starts", "6", "--out", str(out)]) == 2
    assert "other settings" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--robot", "nope"], "nope"),
        (["--robot", "hound", "--features", "lava"], "lava"),
        (["--robot", "hound", "--distances-m", "5"], "--distances-m"),
        (["--robot", "hound", "--affordance", "NOPE"], "no affordance model"),
        (["--robot", "spot", "--affordance", "HOUND"], "not 'spot'"),
    ],
)
def test_bad_input_is_one_line_exit_2(
    args: list[str],
    fragment: str,
    models: dict[str, str],
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
) -> None:
    args = [models["hound"] if a == "HOUND" else str(tmp_path / a) if a == "NOPE" else a
            for a in args]  # fmt: skip
    assert cli.main(["affordance-probe", *args]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "vamos-sim affordance-probe: error:" in err[0] and fragment in err[0]


def test_truth_of_an_earlier_report_is_reused_and_checked(
    tmp_path: Path, models: dict[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    first, second = tmp_path / "first", tmp_path / "second"
    argv = ["affordance-probe", "--robot", "hound", *TINY, "--json"]
    assert cli.main([*argv, "--affordance", models["hound"], "--out", str(first)]) == 0
    before = json.loads((first / "report.json").read_text())
    capsys.readouterr()
    no = str(_constant_model(tmp_path / "no", "hound", logit=-5.0))  # scores 0.007 everywhere
    assert cli.main([*argv, "--affordance", no, "--truth", str(first), "--out", str(second)]) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    after = json.loads((second / "report.json").read_text())
    assert after["timings"]["rollouts_n"] == 0  # nothing rolled out
    assert [(p["truth"], p["causes"]) for p in after["probes"]] == [
        (p["truth"], p["causes"]) for p in before["probes"]
    ]
    # The yes-model agreed on flat ground and nowhere else; the no-model the other way round.
    assert last["by_feature"] == {
        "flat": {"probes": 2, "agree": 0, "agreement": 0.0, "borderline": 0, "unlabelled": 0},
        "step_up": {"probes": 2, "agree": 2, "agreement": 1.0, "borderline": 0, "unlabelled": 0},
    }
    other = [*argv[:-1], "--distances-m", "0.6", "--affordance", no, "--truth", str(first)]
    assert cli.main(other) == 2
    err = capsys.readouterr().err
    assert "--truth: its rollouts differ from these probes' in distances_m" in err
    assert cli.main([*argv, "--affordance", no, "--truth", str(tmp_path / "none")]) == 2
    assert "holds no report.json" in capsys.readouterr().err
