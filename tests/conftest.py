"""Test-session setup shared by every test module."""

from __future__ import annotations

from vamos_sim.logs import route_mujoco_warnings

# MuJoCo's warnings (diverging test rollouts) go to the ``mujoco`` logger, which pytest captures,
# as the CLI does; otherwise MuJoCo appends them to ./MUJOCO_LOG.TXT in the checkout.
route_mujoco_warnings()
