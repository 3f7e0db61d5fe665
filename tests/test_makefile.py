"""``make install`` says what it does and lets pip show its progress (the first install takes
minutes: a silent one looks hung)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_make_install_echoes_and_pip_is_not_quiet() -> None:
    if shutil.which("make") is None:
        pytest.skip("no make")
    # -n: print the recipe without running it; -B: as if the stamp were out of date.
    recipe = subprocess.run(
        ["make", "-n", "-B", "-C", str(ROOT), "install"], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    pip = [ln for ln in recipe if " -m pip install " in ln]
    assert len(pip) == 1, recipe
    assert not {"--quiet", "-q", "-qq", "--progress-bar=off"} & set(pip[0].split()), pip[0]
    assert "--progress-bar on" in pip[0]
    said = [ln for ln in recipe if ln.startswith("echo ")]
    assert any("installing vamos-sim" in ln for ln in said) and any("GB" in ln for ln in said)
    assert recipe.index(pip[0]) > min(recipe.index(ln) for ln in said)  # said before it starts
