"""MJX backend against native MuJoCo, on the test robot, in a subprocess with a hard timeout.

MJX on this CPU compiles for ~25 s and has been seen to hang for good inside XLA, so the check
runs in a child process: a hang fails this test instead of stalling CI. Tiny on purpose: 3
environments, 1.2 s (60 control steps), feet-only sphere collisions on a heightfield.

Tolerance (stated, measured ~1-2 cm): the same cause for every rollout, the same termination step
within 2 control steps (0.04 s), and base (x, y) paths within 3 cm over the common rows. MJX runs
in float32 and its collision and solver differ in detail from C MuJoCo, so bit equality is not
expected.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

CHILD = r"""
import json, sys
sys.path.insert(0, "tests")
import numpy as np
from _testbot import PuckController, puck_qpos, puck_scene, step_up
from test_rollouts import PUCK
from vamos_sim.data import LabelConfig, label_states
from vamos_sim.sim import make_scene

ter = step_up(0.15, at_x=1.0, size=2.0)
model = puck_scene(ter)
starts = np.array([[0.4, 0.6], [0.4, 1.2], [0.4, 1.0]])
h = np.array([0.0, 0.2, np.pi])  # two against the step (wall), one off the terrain edge (fall)
cmd = np.column_stack([np.cos(h), np.sin(h)])
out = {}
for backend in ("native", "mjx"):
    scene = make_scene(ter, PUCK, model=model)
    lab = label_states(scene, puck_qpos(model, ter, starts, h), cmd,
                       config=LabelConfig(horizon_s=1.2), backend=backend)
    out[backend] = {"cause": lab.cause.tolist(), "valid": lab.valid.tolist(),
                    "duration_s": lab.duration_s.tolist(), "path": lab.path.tolist(),
                    "path_len": lab.path_len.tolist()}
print("RESULT" + json.dumps(out))
"""


@pytest.mark.slow
@pytest.mark.mjx
def test_mjx_labels_and_paths_agree_with_native() -> None:
    root = Path(__file__).resolve().parents[1]
    try:
        proc = subprocess.run(
            [sys.executable, "-c", CHILD],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=240,
        )
    except subprocess.TimeoutExpired:
        pytest.fail("the MJX child process did not finish within 240 s (XLA hang?)")
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT"))
    res = json.loads(line[len("RESULT") :])
    nat, mjx = res["native"], res["mjx"]
    assert nat["cause"] == ["wall", "wall", "fall"]
    assert mjx["cause"] == nat["cause"]
    assert all(mjx["valid"]) and all(nat["valid"])
    np.testing.assert_allclose(mjx["duration_s"], nat["duration_s"], atol=0.04 + 1e-9)
    pn, pm = np.array(nat["path"]), np.array(mjx["path"])
    for i in range(3):
        m = min(nat["path_len"][i], mjx["path_len"][i])
        np.testing.assert_allclose(pm[i, :m], pn[i, :m], atol=0.03)
