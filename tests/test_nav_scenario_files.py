"""Scenario files (``vamos_sim.nav.scenario_file``): every built-in survives export -> load field
for field (heights bit for bit), every bad file is one line and exit 2 naming the key, a bench
run on an exported file prints the built-in's JSON line, and ``vamos_sim/Nav-v0`` takes a file."""

from __future__ import annotations

import dataclasses
import io
import json
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vamos_sim import cli
from vamos_sim.nav.scenario_file import (
    FORMAT,
    load_scenario,
    proposer_for,
    read_scenario,
    write_scenario,
)
from vamos_sim.nav.scenarios import SCENARIOS, Scenario, get_scenario


def _differences(a: Scenario, b: Scenario) -> list[str]:
    """The fields in which two scenarios differ (terrain and routes compared member by member,
    heights by their bytes)."""
    out = []
    for f in dataclasses.fields(Scenario):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "terrain":
            for k in ("cell_size", "kind", "params", "seed"):
                if getattr(x, k) != getattr(y, k):
                    out.append(f"terrain.{k}")
            if x.heights.dtype != y.heights.dtype or x.heights.tobytes() != y.heights.tobytes():
                out.append("terrain.heights")
        elif f.name == "routes":
            same = len(x) == len(y) and all(
                (r.name, r.weight, r.mistake) == (s.name, s.weight, s.mistake)
                and r.points.dtype == s.points.dtype
                and np.array_equal(r.points, s.points)
                for r, s in zip(x, y, strict=False)
            )
            if not same:
                out.append("routes")
        elif x != y or type(x) is not type(y):
            out.append(f.name)
    return out


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_every_builtin_round_trips_field_for_field(name: str, tmp_path: Path) -> None:
    for seed in (0, 3):
        sc = get_scenario(name, seed)
        out, npy = write_scenario(sc, tmp_path / f"{name}-{seed}.json")
        assert npy == tmp_path / f"{name}-{seed}.npy"
        back = load_scenario(str(out))
        assert isinstance(back, Scenario) and _differences(sc, back) == [], (name, seed)
        # The comparison sees a difference: another seed's scene has other heights.
        assert "terrain.heights" in _differences(get_scenario(name, seed + 1), back)


def test_export_command_writes_a_file_bench_reads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sub" / "long.json"
    argv = ["scenario", "export", "course-long", "--seed", "4", "--out", str(out)]
    assert cli.main(argv) == 0
    assert "wrote" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert doc["format"] == FORMAT and doc["format_version"] == 1 and doc["heights"] == "long.npy"
    assert _differences(get_scenario("course-long", 4), read_scenario(out)) == []
    # Exists: refused without --force; replaced with it; another kind of file never.
    assert cli.main(argv) == 2
    assert "--force" in capsys.readouterr().err
    assert cli.main([*argv[:4], "1", *argv[5:], "--force"]) == 0
    assert read_scenario(out).seed == 1
    other = tmp_path / "notes.json"
    other.write_text('{"mine": 1}')
    code = cli.main(["scenario", "export", "course-long", "--out", str(other), "--force"])
    assert code == 2 and other.read_text() == '{"mine": 1}'
    assert not (tmp_path / "notes.npy").exists()
    assert "not a scenario file" in capsys.readouterr().err


def test_a_hand_written_file_gets_the_scenario_defaults(tmp_path: Path) -> None:
    h = np.zeros((240, 320), np.float32)  # 16 m x 12 m
    h[:, 200:] = 0.1  # a 0.1 m step across the map: ground, not an obstacle
    np.save(tmp_path / "my-scene.npy", h)
    doc = {
        "format": FORMAT,
        "format_version": 1,
        "name": "my-scene",
        "heights": "my-scene.npy",
        "cell_size": 0.05,
        "start": [2.0, 8.0, -1.5708],
        "goal": [14.0, 1.0],
        "waypoints": [[4.0, 5.0]],
        "routes": [{"name": "ramp", "points": [[2.0, 8.0], [7.0, 5.0], [14.0, 1.0]]}],
    }
    (tmp_path / "my-scene.json").write_text(json.dumps(doc))
    sc = read_scenario(tmp_path / "my-scene.json")
    plain = Scenario(name="x", seed=0, terrain=sc.terrain, start=(0, 0, 0), goal=(0, 0))
    for key in ("track_m", "mistake_rate", "start_jitter", "goal_tolerance_m", "temperature"):
        assert getattr(sc, key) == getattr(plain, key), key
    assert sc.seed == 0 and sc.regions == {} and sc.terrain.kind == "custom"
    assert sc.routes[0].weight == 1.0 and not sc.routes[0].mistake
    assert sc.start == (2.0, 8.0, -1.5708) and sc.goals == ((4.0, 5.0), (14.0, 1.0))
    np.testing.assert_array_equal(sc.terrain.heights, h)


# --- bad files: one line, exit 2, the key named ------------------------------------------------


class _Payload:
    """Unpickling this creates the marker file: proof that code ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str, str]]:
        return (open, (str(self.marker), "w"))


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], np.ndarray]:
    """obstacle-filter seed 0 as a file's JSON object and heights."""
    d = tmp_path_factory.mktemp("good")
    out, npy = write_scenario(get_scenario("obstacle-filter", 0), d / "of.json")
    return json.loads(out.read_text()), np.load(npy)


def _wall(doc: dict[str, Any]) -> list[float]:
    """The centre of obstacle-filter's wall (x 6.5-7.3, y 3-7 shifted by its offset)."""
    return [6.9, 5.0 + doc["terrain"]["params"]["offset"]]


def _set(key: str, value: Any) -> Any:
    return lambda doc, h, d: doc.update({key: value(doc) if callable(value) else value})


def _drop(key: str) -> Any:
    return lambda doc, h, d: doc.pop(key)


def _heights(array: Any) -> Any:
    def edit(doc: dict[str, Any], h: np.ndarray, d: Path) -> None:
        np.save(d / "bad.npy", array(h) if callable(array) else array, allow_pickle=True)
        doc["heights"] = "bad.npy"

    return edit


def _nan(h: np.ndarray) -> np.ndarray:
    h = h.copy()
    h[5, 7] = np.nan
    return h


def _pickle_file(doc: dict[str, Any], h: np.ndarray, d: Path) -> None:
    (d / "bad.npy").write_bytes(pickle.dumps(_Payload(d / "code_ran")))
    doc["heights"] = "bad.npy"


def _pickled_array(doc: dict[str, Any], h: np.ndarray, d: Path) -> None:
    buf = io.BytesIO()
    np.save(buf, np.array([_Payload(d / "code_ran")], dtype=object), allow_pickle=True)
    (d / "bad.npy").write_bytes(buf.getvalue())
    doc["heights"] = "bad.npy"


def _route(value: Any) -> Any:
    return lambda doc, h, d: doc["routes"][0].update(value)


BAD_FILES = {
    "missing goal": (_drop("goal"), ['missing key "goal"', "add it"]),
    "missing heights": (_drop("heights"), ['missing key "heights"']),
    "missing format": (_drop("format"), ['missing key "format"']),
    "other format": (_set("format", "vamos-sim terrain set"), ['"format" must be']),
    "format_version 2": (_set("format_version", 2), ['unknown "format_version" 2', "version 1"]),
    "unknown key": (_set("goal_tolerance", 1.0), ['unknown key "goal_tolerance"', "valid keys"]),
    "start a string": (_set("start", "2, 8"), ['"start" must be a list of 3 numbers']),
    "start of 2": (_set("start", [1.5, 5.0]), ['"start" must be a list of 3 numbers']),
    "goal a bool": (_set("goal", [True, 5.0]), ['"goal" must be a list of 2 numbers']),
    "cell_size a string": (_set("cell_size", "0.05"), ['"cell_size" must be a cell size > 0']),
    "cell_size 0": (_set("cell_size", 0), ['"cell_size" must be a cell size > 0']),
    "track_m 1.5": (_set("track_m", 1.5), ['"track_m" must be an integer']),
    "track_m 9": (_set("track_m", 9), ['"track_m" must be an integer in 1..5']),
    "mistake_rate 2": (_set("mistake_rate", 2.0), ['"mistake_rate" must be a probability']),
    "jitter of 1": (_set("start_jitter", [0.3]), ['"start_jitter" must be a list of 2']),
    "regions a list": (_set("regions", [1, 2]), ['"regions" must be an object']),
    "region upside down": (_set("regions", {"r": [3, 1, 0, 1]}), ["region 'r'", "x0 < x1"]),
    "route of 1 point": (_route({"points": [[1.0, 1.0]]}), ['"routes[0].points" must be']),
    "route weight 0": (_route({"weight": 0}), ["route 'left'", '"weight" must be a number > 0']),
    "route mistake 1": (_route({"mistake": 1}), ['"routes[0].mistake" must be true or false']),
    "route without name": (lambda doc, h, d: doc["routes"][0].pop("name"), ['"routes[0]"']),
    "NaN in the JSON": (_set("start", float("nan")), ["is not JSON", "NaN"]),
    "heights not .npy": (_set("heights", "of.npz"), ['"heights" must be the path of a .npy']),
    "heights absent": (_set("heights", "gone.npy"), ["\"heights\" 'gone.npy': no such file"]),
    "heights 1-D": (_heights(lambda h: h[0]), ['"heights"', "(rows, cols)", "shape (280,)"]),
    "heights 3-D": (_heights(lambda h: h[None]), ['"heights"', "shape (1, 200, 280)"]),
    "heights of text": (_heights(np.array([["a", "b"], ["c", "d"]])), ["real numbers", "<U1"]),
    "NaN heights": (_heights(_nan), ['"heights"', "1 NaN or infinite cells"]),
    "a pickle file": (_pickle_file, ['"heights"', "pickles are never loaded"]),
    "a pickled array": (_pickled_array, ['"heights"', "pickles are never loaded"]),
    "start off the map": (_set("start", [0.4, 5.0, 0.0]), ['"start" (0.4, 5)', "off the map"]),
    "goal off the map": (_set("goal", [14.5, 5.0]), ['"goal" (14.5, 5) is off the map']),
    "start in the wall": (
        _set("start", lambda doc: [*_wall(doc), 0.0]),
        ['"start"', "inside an obstacle", "a step of 0.80 m"],
    ),
    "goal in the wall": (_set("goal", _wall), ['"goal"', "inside an obstacle"]),
    "waypoint in the wall": (_set("waypoints", lambda doc: [_wall(doc)]), ['"waypoints[0]"']),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_a_bad_file_is_one_line_naming_the_key(
    case: str,
    good: tuple[dict[str, Any], np.ndarray],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    edit, fragments = BAD_FILES[case]
    doc, h = json.loads(json.dumps(good[0])), good[1]
    np.save(tmp_path / "of.npy", h)
    edit(doc, h, tmp_path)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    code = cli.main(["bench", "--scenario", str(path), "--robot", "hound", "--runs", "1"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(("INFO", "DEBUG"))]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"vamos-sim bench: error: scenario file {str(path)!r}: "), err
    for f in fragments:
        assert f in lines[0], lines[0]
    assert not (tmp_path / "code_ran").exists()  # nothing in a pickle ran


def test_the_unedited_file_is_good(good: tuple[dict[str, Any], np.ndarray], tmp_path: Path) -> None:
    """The cases above fail by their edit alone: the file they edit loads, and a wall point
    moved off the wall (1.5 m before it) is ground again."""
    doc, h = good
    np.save(tmp_path / "of.npy", h)
    x, y = _wall(doc)
    (tmp_path / "ok.json").write_text(json.dumps(doc | {"goal": [x - 1.5, y]}))
    assert read_scenario(tmp_path / "ok.json").goal == (x - 1.5, y)


def test_a_file_without_routes_is_refused_by_the_scripted_proposer(
    good: tuple[dict[str, Any], np.ndarray], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc, h = good
    np.save(tmp_path / "of.npy", h)
    for routes in ([], [r for r in doc["routes"] if r["mistake"]]):
        (tmp_path / "bare.json").write_text(json.dumps(doc | {"routes": routes}))
        sc = read_scenario(tmp_path / "bare.json")  # a valid file: only the proposer needs routes
        with pytest.raises(ValueError, match="has no routes, and the scripted proposer"):
            proposer_for(sc)
        argv = ["bench", "--scenario", str(tmp_path / "bare.json"), "--robot", "hound"]
        assert cli.main([*argv, "--proposer", "scripted"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and '"routes"' in err, err


def test_bench_on_an_exported_file_prints_the_builtins_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """obstacle-filter: a temperature (1.0) and a mistake rate (0.6) of its own, which the file
    must carry for the planner to draw the same candidates."""
    out = tmp_path / "of.json"
    assert (
        cli.main(["scenario", "export", "obstacle-filter", "--seed", "1", "--out", str(out)]) == 0
    )
    lines = []
    for scenario in (str(out), "obstacle-filter"):
        argv = ["bench", "--scenario", scenario, "--robot", "hound", "--runs", "1", "--seed", "1"]
        argv += ["--proposer", "scripted"]  # a file's default is the sampler
        assert cli.main([*argv, "--timeout-s", "8", "--json", "--quiet"]) == 0
        doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        doc.pop("wall_s")
        lines.append(doc)
    assert lines[0] == lines[1] and lines[0]["scenario"] == "obstacle-filter"
    assert sum(lines[0]["with_modulation"]["chosen_routes"].values()) >= 1  # it planned


# --- the gymnasium face ------------------------------------------------------------------------


def test_nav_v0_takes_a_file_and_matches_the_builtin_id(tmp_path: Path) -> None:
    gym = pytest.importorskip("gymnasium")
    import vamos_sim.nav.envs as envs

    assert envs.NAV_ID in envs.env_ids()
    out, _ = write_scenario(get_scenario("cross-embodiment", 0), tmp_path / "ce.json")
    env = gym.make(envs.NAV_ID, scenario=str(out), robot="hound", proposer="scripted", timeout_s=8)
    ref = gym.make("vamos_sim/CrossEmbodiment-Hound-v0", timeout_s=8)
    for e in (env, ref):
        assert isinstance(e.unwrapped, envs.NavEnv)
    (o1, i1), (o2, i2) = env.reset(seed=2), ref.reset(seed=2)
    assert i1["outcome"] == i2["outcome"] == "plan" and o1["candidate_mask"].sum() >= 1
    done = False
    for _ in range(3):
        for k in o1:
            np.testing.assert_array_equal(o1[k], o2[k], err_msg=k)
        if done:
            break
        (o1, r1, t1, u1, i1), (o2, r2, t2, u2, i2) = env.step(0), ref.step(0)
        assert (r1, t1, u1, i1) == (r2, t2, u2, i2)
        done = t1 or u1
    env.close()
    ref.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"proposer": "planner:runs/p"}, "proposer 'planner:runs/p' is not built yet"),
        ({"proposer": "vlm"}, "unknown proposer 'vlm'; valid: 'sampler', 'scripted'"),
        ({"scene_seed": 3}, "scene_seed=3 builds a built-in scenario"),
        ({"scenario": "courses"}, "is a suite"),
        ({"scenario": "nope.json"}, "scenario file 'nope.json': no such file"),
    ],
)
def test_nav_v0_refuses_what_it_cannot_run(
    kwargs: dict[str, Any], message: str, tmp_path: Path
) -> None:
    gym = pytest.importorskip("gymnasium")
    import vamos_sim.nav.envs as envs

    out, _ = write_scenario(get_scenario("course-mounds", 0), tmp_path / "m.json")
    args = {"scenario": str(out), "robot": "hound"} | kwargs
    with pytest.raises(ValueError, match=message.replace("(", r"\(")) as e:
        gym.make(envs.NAV_ID, **args)
    assert "\n" not in str(e.value)
