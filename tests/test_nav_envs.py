"""The gymnasium envs refuse an action they cannot take: outside ``Discrete(P)`` or on a row of
``candidate_mask`` that holds no candidate (an error naming the valid rows, nothing stepped)."""

from __future__ import annotations

import re

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")


def test_actions_outside_the_space_or_masked_out_are_refused() -> None:
    import vamos_sim.nav.envs as envs

    env = gym.make("vamos_sim/CrossEmbodiment-Hound-v0", timeout_s=15.0)
    obs, info = env.reset(seed=1)
    mask = obs["candidate_mask"]
    n = int(mask.sum())
    assert info["outcome"] == "plan" and 1 <= n < envs.MAX_CANDIDATES
    assert mask.tolist() == [1] * n + [0] * (envs.MAX_CANDIDATES - n)  # rows 0..n-1
    t0 = env.unwrapped.t
    for bad in (99, -1, 1.5, envs.MAX_CANDIDATES, True, "0"):
        with pytest.raises(ValueError, match=r"outside the action space Discrete\(8\)"):
            env.step(bad)
    masked = re.escape(f"action {n} is masked out: candidate_mask[{n}] is 0 (rows 0..{n - 1}")
    with pytest.raises(ValueError, match=masked):
        env.step(n)
    with pytest.raises(ValueError, match="masked out"):
        env.step(np.int64(envs.MAX_CANDIDATES - 1))
    assert env.unwrapped.t == t0  # nothing was stepped
    # sample() draws among this decision's candidates (gymnasium's mask= still works).
    env.action_space.seed(0)
    assert {int(env.action_space.sample()) for _ in range(200)} == set(range(n))
    assert env.action_space.sample(mask=np.eye(envs.MAX_CANDIDATES, dtype=np.int8)[2]) == 2
    *_, info = env.step(np.int64(n - 1))  # the last candidate is taken
    assert env.unwrapped.t > t0 and info["outcome"] in ("plan", "goal", "fall", "stuck", "timeout")
    env.close()
