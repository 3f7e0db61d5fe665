"""The package works when installed from its wheel, away from the source tree.

Builds the wheel (``pip wheel --no-deps --no-build-isolation``, offline) from a copy of the
project, installs it with ``--no-deps`` into a fresh virtual environment whose only link to the
dependencies is a ``.pth`` line naming this environment's site-packages (read as a plain path,
so the editable install of the checkout stays out of it), and runs from a directory outside the
checkout: ``vamos-sim --help``, a small terrain set from a shipped preset, and a Hound
``label_rollouts`` (the robot MJCF shipped as package data). No network is used.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: What the wheel is built from (links kept: vamos_sim/assets -> assets, ...).
SOURCES = ("pyproject.toml", "README.md", "vamos_sim", "assets", "terrains", "policies")

PIP = (sys.executable, "-m", "pip", "-q")
SMALL_SET = ("--count", "2", "--workers", "1", "--no-progress")
LABEL = """
import json, sys
import numpy as np
import vamos_sim
from vamos_sim.data import label_rollouts
from vamos_sim.robots import get_robot
from vamos_sim.terrain import load_set
t = load_set("set")[1]  # the ramp
lab = label_rollouts("hound", t, np.array([[5.0, 5.0], [3.0, 3.0]]), np.array([0.0, 1.0]), seed=0)
print(json.dumps({"package": vamos_sim.__file__, "mjcf": str(get_robot("hound").mjcf_path),
                  "causes": [str(c) for c in lab.cause]}))
"""


def _copy_sources(dest: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "train_state", "*.tmp")
    for name in SOURCES:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, symlinks=True, ignore=ignore)
        elif src.exists():
            shutil.copy2(src, dest / name)


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, f"{cmd} -> {p.returncode}\n{p.stdout}\n{p.stderr}"
    return p


@pytest.mark.timeout(600)
def test_installed_wheel_runs_outside_the_checkout(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env |= {"PIP_NO_INDEX": "1", "PIP_DISABLE_PIP_VERSION_CHECK": "1", "MUJOCO_GL": "disable"}
    src = tmp_path / "src"
    src.mkdir()
    _copy_sources(src)
    _run(
        [*PIP, "wheel", ".", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "dist")],
        src,
        env,
    )
    (wheel,) = (tmp_path / "dist").glob("vamos_sim-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for shipped in (
        "vamos_sim/assets/hound.xml",
        "vamos_sim/assets/spot_proxy.xml",
        "vamos_sim/terrain/presets/demo.json",
        "vamos_sim/policies/README.md",
    ):
        assert shipped in names, f"{shipped} is not in the wheel"
    assert not [n for n in names if "train_state" in n]

    # A fresh environment; the dependencies come from this one through a .pth path line.
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(
        subprocess.check_output(
            [py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"]
        )
        .decode()
        .strip()
    )
    (site / "_vamos_test_deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    _run(
        [*PIP, "--python", str(py), "install", "--no-deps", "--no-index", str(wheel)],
        tmp_path,
        env,
    )

    work = tmp_path / "elsewhere"
    work.mkdir()
    cli = str(env_dir / "bin" / "vamos-sim")
    out = _run([cli, "--help"], work, env).stdout
    assert "terrains generate" in out and "vlm-data" in out
    _run(
        [cli, "terrains", "generate", "--out", "set", "--preset", "demo", *SMALL_SET],
        work,
        env,
    )
    assert json.loads((work / "set" / "manifest.json").read_text())["complete"] is True
    got = json.loads(_run([str(py), "-c", LABEL], work, env).stdout.strip().splitlines()[-1])
    assert Path(got["package"]).is_relative_to(env_dir), got  # the wheel, not the checkout
    assert Path(got["mjcf"]).is_relative_to(env_dir), got
    assert len(got["causes"]) == 2 and "invalid" not in got["causes"], got
    assert not (work / "MUJOCO_LOG.TXT").exists()
