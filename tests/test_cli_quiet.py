"""What a command prints is its own: ``--quiet`` leaves stdout and stderr empty on success and
one line on a refusal, whatever the libraries underneath print (rsl-rl's configuration)."""

from __future__ import annotations

from pathlib import Path

import pytest

from vamos_sim import cli

#: A train-policy run of one tiny iteration on flat ground (a few seconds).
_TINY = [
    "--iterations",
    "1",
    "--num-envs",
    "2",
    "--num-threads",
    "1",
    "--state-dir",
    "None",
    "--ppo.num-steps-per-env",
    "2",
    "--env.episode-s",
    "0.4",
    "--env.curriculum.kinds",
    "rolling",
    "--env.curriculum.num-levels",
    "1",
    "--env.curriculum.tile-size-m",
    "6.0",
    "--env.curriculum.border-m",
    "1.0",
    "--env.curriculum.max-init-level",
    "0",
]


def test_train_policy_quiet_prints_nothing_and_refusals_one_line(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert cli.main(["train-policy", "--quiet", "--out", str(out), *_TINY]) == 0
    printed = capfd.readouterr()
    assert printed.out == "" and printed.err == ""
    # rsl-rl's configuration is kept, in the run's log.
    assert "rsl-rl: " in (out / "train.log").read_text()
    # A refusal that comes after the trainer is built (a resume changing the action scale).
    argv = ["train-policy", "--quiet", "--out", str(out), *_TINY, "--resume"]
    assert cli.main([*argv, "--env.action-scale", "0.1"]) == 2
    printed = capfd.readouterr()
    assert printed.out == "" and len(printed.err.splitlines()) == 1, printed
    assert "--env.action-scale" in printed.err


def test_bench_progress_moves_in_simulated_seconds_before_any_run_ends(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import logging

    from vamos_sim import logs
    from vamos_sim.nav import runner

    lines: list[tuple[str, bool]] = []  # (progress line, every run still going)

    class _Seen(logs.Progress):
        def _line(self) -> None:
            super()._line()
            lines.append((self.line(), self.n < self.total if self.total else False))

    def _progress(total: int | None, **kw: object) -> logs.Progress:
        return _Seen(total, interval_s=0.0, tty=False, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(runner, "progress", _progress)
    logs.set_quiet(False)
    caplog.set_level(logging.INFO, logger="vamos_sim.progress")
    argv = ["bench", "--scenario", "cross-embodiment", "--robot", "hound", "--runs", "1"]
    assert cli.main([*argv, "--timeout-s", "6"]) == 0
    # 2 runs (one per mode) of up to 6 simulated seconds: a 12 sim-s budget, counted as it runs.
    assert lines and all("/12 sim-s" in ln for ln, _ in lines), lines
    assert "bench cross-embodiment/hound (2 runs): " in lines[0][0]
    counts = [int(ln.split(": ")[1].split("/")[0]) for ln, _ in lines]
    assert counts == sorted(counts) and counts[-1] == 12
    assert len({c for c in counts if 0 < c < 6}) >= 3  # moved before either run could end
    assert any("left" in ln for ln, _ in lines)
