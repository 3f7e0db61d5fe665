"""Robot plugins: registration through the ``vamos_sim.robots`` entry points, ``robots list``,
``--robot`` validated against the registry, and bad plugins refused naming the plugin and part."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from _plugins import jackal_registered, plugins_on_path, write_dist

from vamos_sim import cli
from vamos_sim.errors import UserError
from vamos_sim.robots import (
    BUILTIN_ROBOTS,
    get_robot,
    refused_robots,
    robot_sources,
    robots,
    validate_robot,
)

#: A plugin module: the Jackal's spec with one part changed (``{change}``: a replace() argument).
_VARIANT = """
import dataclasses
import numpy as np
from vamos_sim_jackal import robot as _jackal

class _WrongShape:
    control_dt = 0.02
    def __init__(self, model): self.nu = model.nu
    def reset(self, qpos, commands): pass
    def __call__(self, qpos, qvel, t): return np.zeros((len(qpos), self.nu + 1))

def robot():
    return dataclasses.replace(_jackal(), name={name!r}, {change})
"""


def _variant(tmp: Path, name: str, change: str, *, dist: str = "badbot-dist") -> Path:
    mod = f"badbot_{name.replace('-', '_')}"
    return write_dist(
        tmp / mod,
        dist,
        {name: f"{mod}:robot"},
        modules={mod: _VARIANT.format(name=name, change=change)},
    )


def test_builtins_pass_the_contract_checks() -> None:
    assert robots()[:2] == BUILTIN_ROBOTS == ("spot", "hound")
    for name in BUILTIN_ROBOTS:
        validate_robot(get_robot(name))
        assert robot_sources()[name] == "built-in"


def test_plugin_is_registered_and_listed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = robots()
    with jackal_registered(tmp_path):
        assert robots() == ("spot", "hound", "jackal")
        src = robot_sources()["jackal"]
        assert src == "plugin vamos-sim-jackal 0.1.0 (jackal = vamos_sim_jackal:robot)"
        assert cli.main(["robots", "list"]) == 0
        out = capsys.readouterr().out
        line = next(x for x in out.splitlines() if x.startswith("jackal"))
        assert "plugin vamos-sim-jackal 0.1.0" in line and "17 kg" in line
        assert cli.main(["robots", "list", "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert [r["name"] for r in doc["robots"]] == ["spot", "hound", "jackal"]
        assert doc["refused"] == {}
    assert robots() == before  # as it was (without the plugin unless it is pip-installed)


@pytest.mark.parametrize(
    ("change", "part"),
    [
        ("base_body='chassis_link'", "base body: no body 'chassis_link' in the MJCF"),
        ("make_controller=_WrongShape", "controller: wrong shape: returned controls of shape"),
        ("mjcf_path=__import__('pathlib').Path(__file__)", "MJCF: "),
        ("camera=None", "camera: give a RobotCamera"),
        ("contact_points=((0.0, 0.0, -0.1),)", "contact_points: need K >= 3"),
        ("default_joint_pos=(0.0,)", "default_joint_pos: has 1 positions"),
    ],
)
def test_a_plugin_lacking_a_part_is_refused_naming_plugin_and_part(
    tmp_path: Path, change: str, part: str
) -> None:
    from _plugins import JACKAL_SRC

    with plugins_on_path(_variant(tmp_path, "badbot", change), JACKAL_SRC):
        assert "badbot" not in robots()
        reason = refused_robots()["badbot"]
        assert reason.startswith("robot plugin badbot-dist 0.1.0 (badbot = badbot_badbot:robot)")
        assert part in reason and "\n" not in reason
        with pytest.raises(UserError, match="badbot-dist") as e:
            get_robot("badbot")
        assert part in str(e.value)
        # The rest of the registry is untouched.
        assert robots()[:2] == BUILTIN_ROBOTS


def test_an_mjcf_that_does_not_compile_is_refused(tmp_path: Path) -> None:
    from _plugins import JACKAL_SRC

    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='base'><geom type='sphere'/></body></mujoco>")
    with plugins_on_path(
        _variant(tmp_path, "badxml", f"mjcf_path=__import__('pathlib').Path({str(bad)!r})"),
        JACKAL_SRC,
    ):
        reason = refused_robots()["badxml"]
        assert "MJCF: " in reason and "does not compile" in reason and str(bad) in reason


@contextmanager
def _installed(tmp: Path, plugin: str | None) -> Iterator[None]:
    """The block with ``plugin`` (None, or "jackal": as after the README's ``pip install -e
    examples/jackal_plugin``) registered, so a test holds whatever plugins a user installed."""
    if plugin is None:
        yield
    else:
        assert plugin == "jackal"
        with jackal_registered(tmp / "installed"):
            yield


@pytest.mark.parametrize("installed", [None, "jackal"])
def test_a_name_clash_with_a_builtin_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], installed: str | None
) -> None:
    from _plugins import JACKAL_SRC

    with (
        _installed(tmp_path, installed),
        plugins_on_path(_variant(tmp_path, "hound", "command_speed=2.0"), JACKAL_SRC),
    ):
        with pytest.raises(UserError, match=r"badbot-dist.*name 'hound' is taken by the built-in"):
            get_robot("hound")
        assert cli.main(["bench", "--scenario", "cross-embodiment", "--robot", "hound"]) == 2
        err = capsys.readouterr().err.strip()
        assert "name 'hound' is taken by the built-in robot" in err and len(err.splitlines()) == 1
        assert cli.main(["robots", "list"]) == 0
        # The name column is as wide as the longest registered name (an installed plugin's too).
        out = capsys.readouterr().out
        assert re.search(r"^hound +REFUSED: robot plugin badbot-dist", out, re.MULTILINE), out
    assert get_robot("hound").command_speed == 1.0  # never overridden


def test_entry_point_name_must_match_the_spec(tmp_path: Path) -> None:
    from _plugins import JACKAL_SRC

    root = write_dist(tmp_path / "mismatch", "mismatch-dist", {"rover": "vamos_sim_jackal:robot"})
    with plugins_on_path(root, JACKAL_SRC):
        assert (
            "name: the entry point is named 'rover' but its RobotSpec is 'jackal'"
            in (refused_robots()["rover"])
        )


@pytest.mark.parametrize(
    "argv",
    [
        ["collect", "--robot", "cat", "--terrains", "t", "--out", "o"],
        ["train-affordance", "--robot", "cat", "--data", "d", "--out", "o"],
        ["affordance-map", "--robot", "cat", "--out", "m.png"],
        ["bench", "--scenario", "cross-embodiment", "--robot", "cat"],
    ],
)
def test_unknown_robot_is_one_line_listing_the_registered(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "'cat'" in err and "spot, hound" in err
