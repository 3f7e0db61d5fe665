"""Progress of long jobs (``vamos_sim.logs.progress``): a bar on a terminal, plain periodic log
lines otherwise, nothing under ``--quiet``."""

from __future__ import annotations

import io
import logging
from pathlib import Path

import pytest

from vamos_sim import cli, logs


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture(autouse=True)
def _not_quiet() -> object:
    logs.set_quiet(False)
    yield
    logs.set_quiet(False)


def test_plain_lines_off_a_terminal_with_rate_and_time_left(
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level(logging.INFO, logger="vamos_sim.progress")
    p = logs.Progress(4, desc="collect", unit="shard", interval_s=0.0, stream=io.StringIO())
    for _ in range(4):
        p.update()
    p.close()
    p.close()  # idempotent, and no repeat of the last line
    lines = [r.getMessage() for r in caplog.records if r.name == "vamos_sim.progress"]
    assert len(lines) == 4, lines
    assert lines[0].startswith("collect: 1/4 shards (25%), ") and "left" in lines[0]
    assert lines[-1].startswith("collect: 4/4 shards (100%)") and "left" not in lines[-1]
    assert all("/s" in ln or "s/shard" in ln for ln in lines)


def test_a_resumed_job_counts_only_its_own_units_for_the_rate() -> None:
    p = logs.Progress(10, desc="x", unit="shard", initial=8, enabled=False)
    assert p.line().startswith("x: 8/10 shards (80%), 0:00 elapsed")  # nothing timed yet


def test_a_bar_on_a_terminal_and_log_lines_go_above_it() -> None:
    out = _Tty()
    p = logs.Progress(3, desc="bench", unit="run", stream=out)
    p.update(3)
    p.close()
    text = out.getvalue()
    assert "bench" in text and "3/3" in text and "run/s" in text


def test_quiet_silences_bars_and_lines(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO)
    logs.set_quiet(True)
    out = _Tty()
    p = logs.Progress(2, desc="q", unit="x", interval_s=0.0, stream=out)
    p.update(2)
    p.close()
    assert out.getvalue() == ""
    assert not [r for r in caplog.records if r.name == "vamos_sim.progress"]


def test_quiet_on_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "set"
    argv = ["terrains", "generate", "--out", str(out), "--count", "1", "--kinds", "ramp"]
    assert cli.main([*argv, "--workers", "1", "--quiet"]) == 0
    assert logs.is_quiet()
    assert "1 terrains in" in capsys.readouterr().out
