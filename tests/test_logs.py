"""MuJoCo's warnings go through ``logging`` (no MUJOCO_LOG.TXT); MJX import noise is one line;
every output file of every command has the same mode."""

from __future__ import annotations

import logging
import os
import stat
from pathlib import Path

import mujoco
import pytest

from vamos_sim import logs
from vamos_sim.outputs import file_mode
from vamos_sim.planner.vlm_data import VlmDataConfig
from vamos_sim.planner.vlm_data import run as vlm_run
from vamos_sim.terrain import TerrainSetConfig, generate_set

XML = '<mujoco><worldbody><body><freejoint/><geom size=".1"/></body></worldbody></mujoco>'


def test_mujoco_warnings_are_logged_not_written_to_cwd(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(logs, "_seen", logs.Counter())
    logs.route_mujoco_warnings()
    m = mujoco.MjModel.from_xml_string(XML)
    with caplog.at_level(logging.DEBUG, logger="mujoco"):
        for _ in range(logs.MAX_REPEATS + 3):
            d = mujoco.MjData(m)  # MuJoCo reports a warning once per MjData
            d.qpos[0] = float("nan")
            mujoco.mj_checkPos(m, d)
    warned = [r for r in caplog.records if r.name == "mujoco" and r.levelno == logging.WARNING]
    assert "Nan, Inf or huge value in QPOS" in warned[0].getMessage()
    assert len(warned) == logs.MAX_REPEATS + 1  # then one note, then DEBUG only
    assert "DEBUG level only" in warned[-1].getMessage()
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_quiet_mjx_import_turns_prints_into_one_debug_line(
    capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.DEBUG, logger="mujoco.mjx"), logs.quiet_mjx_import():
        print("Failed to import warp: No module named 'warp'")
        print("Failed to import mujoco_warp: No module named 'warp'")
    assert capsys.readouterr().out == ""
    (rec,) = [r for r in caplog.records if r.name == "mujoco.mjx"]
    assert "Failed to import warp" in rec.getMessage() and "JAX backend" in rec.getMessage()


def test_every_output_file_has_the_same_mode(tmp_path: Path) -> None:
    generate_set(
        TerrainSetConfig(out=tmp_path / "set", count=1, kinds=("ramp",), workers=1, progress=False)
    )
    vlm_run(VlmDataConfig(out=tmp_path / "vlm", source="unicycle", terrains=1, images=False))
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert len(files) > 4
    modes = {str(p.relative_to(tmp_path)): oct(stat.S_IMODE(os.stat(p).st_mode)) for p in files}
    assert set(modes.values()) == {oct(file_mode())}, modes
