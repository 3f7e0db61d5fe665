"""The learned Spot-proxy policy at run time: load ``policies/spot_proxy`` and walk with it.

``policies/spot_proxy/`` holds ``policy.npz`` (the actor's weights as plain arrays: observation
normaliser + MLP, built in code by ``actor.build_actor``; a few hundred kB) and ``manifest.json``
(algorithm, library and version, iterations, env steps, wall time, seed, the training command,
the network, the weights' content hash, the observation layout and its hash, the action
definition, evaluation figures), written by ``vamos_sim.locomotion.policy.export_policy``.
``policy_identity`` names what decides how the policy walks (weights, network, action block,
observation layout), so a new file format is not a new policy.

``ResidualTrotPolicy`` runs it: every second 100 Hz step (50 Hz, the training rate) the actor
reads the observation (``observations.policy_observation``, the training code's own); its residual
(``residual.split_action``), held for two steps, offsets the command the perceptive trot is
given and is added to the trot's joint targets. ``make_policy_controller(model)`` is the
engine-facing factory (a ``SpotController``); without a shipped policy it falls back to the trot
with one warning. torch is imported only when a policy is loaded.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim._resources import resource
from vamos_sim.robots.actor import build_actor, read_weights
from vamos_sim.robots.gait import make_trot_controller
from vamos_sim.robots.gait_terrain import Bilinear, terrain_from_model
from vamos_sim.robots.observations import base_yaw, check_layout, height_scan, policy_observation
from vamos_sim.robots.residual import (
    NUM_ACTIONS,
    TrotDriver,
    joint_offsets,
    offset_command,
    split_action,
)
from vamos_sim.robots.spot import LocomotionState, SpotController
from vamos_sim.terrain import Terrain

#: The shipped policy's manifest format (2: weights as arrays; 1 was a TorchScript archive).
POLICY_FORMAT, POLICY_VERSION = "vamos-sim locomotion policy", 2
#: The ``action`` entries ``load_policy`` reads: with the weights, they decide the walk.
ACTION_KEYS = (
    "scale_rad",
    "command_scale",
    "clip",
    "policy_dt_s",
    "trot_dt_s",
    "offset_when_walking",
    "stand_with_trot",
)


def policy_dir() -> Path:
    """Where the shipped Spot-proxy policy lives (``policies/spot_proxy``, package data)."""
    return resource("policies", "spot_proxy", must_exist=False)


def policy_identity(manifest: dict[str, Any]) -> str:
    """sha256 of what decides how a policy walks, read off its manifest: the weights' content
    hash, the network, the ``ACTION_KEYS`` of its action block and the observation layout. Not
    the file's bytes, the training record or prose: re-exporting the same weights in another
    container, or editing the description, leaves it as it was."""
    act = manifest.get("action", {})
    blob = {
        "weights_sha256": manifest.get("weights_sha256"),
        "network": manifest.get("network"),
        "action": {k: act.get(k) for k in ACTION_KEYS},
        "obs_layout_hash": manifest.get("obs_layout_hash"),
    }
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


def shipped_policy_identity(directory: Path | None = None) -> str:
    """``policy_identity`` of the policy in ``directory`` (default the shipped one); "" where
    there is none or its manifest is not this format's."""
    d = policy_dir() if directory is None else Path(directory)
    try:
        man = json.loads((d / "manifest.json").read_text())
    except (OSError, ValueError):
        return ""
    if man.get("format") != POLICY_FORMAT or man.get("format_version") != POLICY_VERSION:
        return ""
    return policy_identity(man)


def read_policy_manifest(directory: Path) -> dict[str, Any]:
    """The manifest of a shipped policy, checked against this code's format, observation layout
    and robot (a mismatch is a ``ValueError`` naming it)."""
    man = json.loads((directory / "manifest.json").read_text())
    if man.get("format") != POLICY_FORMAT:
        raise ValueError(f"{directory}/manifest.json is not a {POLICY_FORMAT!r} manifest.")
    if man.get("format_version") != POLICY_VERSION:
        raise ValueError(
            f"{directory} holds a policy of format version {man.get('format_version')} "
            f"(version 1 was a TorchScript archive, which runs code when loaded); this code "
            f"reads version {POLICY_VERSION}: export it again from its training checkpoint "
            "with scripts/train_policy_export.py."
        )
    if man.get("robot") != "spot":
        raise ValueError(f"{directory} holds a policy for robot {man.get('robot')!r}, not 'spot'.")
    check_layout(directory, man)
    return man


def load_actor(directory: Path) -> tuple[Any, dict[str, Any]]:
    """(actor module, manifest) of the policy in ``directory``; its weights are checked
    against the manifest's ``weights_sha256`` (``actor.read_weights``)."""
    man = read_policy_manifest(directory)
    arrays = read_weights(directory / man["policy_file"], man["network"], man["weights_sha256"])
    return build_actor(arrays, man["network"]), man


class ResidualTrotPolicy:
    """``LocomotionPolicy``: the perceptive trot plus the learned residual (module docstring)."""

    def __init__(
        self,
        actor: Any,
        terrain: Terrain,
        origin: tuple[float, float],
        *,
        action_scale: float,
        command_scale: tuple[float, float, float],
        action_clip: float,
        policy_every: int = 2,
        offset_when_walking: bool = False,
        stand_with_trot: bool = False,
    ) -> None:
        self.actor = actor
        self.terrain, self.origin = terrain, origin
        self._ground = Bilinear(terrain)
        self.action_scale, self.action_clip = float(action_scale), float(action_clip)
        self.command_scale = command_scale
        self.policy_every = int(policy_every)
        self.offset_when_walking = bool(offset_when_walking)
        self.stand_with_trot = bool(stand_with_trot)
        self.trot = TrotDriver(terrain, origin, 1)
        self._k = 0
        self._last = np.zeros((1, NUM_ACTIONS))
        self._dq = np.zeros((1, 12))
        self._dcmd = np.zeros((1, 3))

    @property
    def control_dt(self) -> float:
        """Seconds between calls: the trot's step (the actor runs every ``policy_every``)."""
        return self.trot.control_dt

    def reset(self, num_envs: int) -> None:
        """New episodes: the trot's memory, the clock, the last action."""
        self.trot = TrotDriver(self.terrain, self.origin, num_envs, config=self.trot.gait.config)
        self._k = 0
        self._last = np.zeros((num_envs, NUM_ACTIONS))
        self._dq = np.zeros((num_envs, 12))
        self._dcmd = np.zeros((num_envs, 3))

    def __call__(self, state: LocomotionState, command: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 3) body-frame command -> (N, 12) joint targets, rad."""
        if self._k % self.policy_every == 0:
            ground = height_scan(self._ground, self.origin, state.base_pos, base_yaw(state))
            obs = policy_observation(state, command, self._last, self.trot.phase, ground)
            import torch

            with torch.inference_mode():
                a = self.actor(torch.from_numpy(obs)).numpy().astype(np.float64)
            a = np.clip(np.nan_to_num(a), -self.action_clip, self.action_clip)
            self._last = a
            self._dq, self._dcmd = split_action(a, self.action_scale, self.command_scale)
        self._k += 1
        stand = self.trot.gait.config.stand_speed
        above = stand if self.offset_when_walking else 0.0
        dq = joint_offsets(self._dq, command, stand if self.stand_with_trot else 0.0)
        return self.trot.targets(state, offset_command(command, self._dcmd, above)) + dq


def load_policy(model: mujoco.MjModel, directory: Path | None = None) -> ResidualTrotPolicy:
    """The shipped policy in ``directory`` (default ``policy_dir()``) for a compiled scene."""
    d = policy_dir() if directory is None else Path(directory)
    actor, man = load_actor(d)
    terrain, origin = terrain_from_model(model)
    act = man["action"]
    return ResidualTrotPolicy(
        actor,
        terrain,
        origin,
        action_scale=act["scale_rad"],
        command_scale=tuple(act["command_scale"]),
        action_clip=act["clip"],
        policy_every=round(act["policy_dt_s"] / act["trot_dt_s"]),
        offset_when_walking=bool(act.get("offset_when_walking", False)),
        stand_with_trot=bool(act.get("stand_with_trot", False)),
    )


def make_policy_controller(model: mujoco.MjModel, directory: Path | None = None) -> SpotController:
    """The learned policy behind the world-command wrapper, for ``RobotSpec.make_controller``.

    A missing ``policies/spot_proxy`` (or a scene without the "terrain" hfield the policy reads)
    falls back to the perceptive trot, with one warning."""
    d = policy_dir() if directory is None else Path(directory)
    has_terrain = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "terrain") >= 0
    if not (d / "manifest.json").is_file() or not has_terrain:
        why = f"no learned policy at {d}" if has_terrain else "the scene has no 'terrain' hfield"
        warnings.warn(f"{why}: the Spot-proxy walks with the perceptive trot.", stacklevel=2)
        return make_trot_controller(model)
    import torch

    torch.set_num_threads(1)
    return SpotController(model, load_policy(model, d))


#: The policy the registry's factory loads (``policy_identity``): ``data.rows.controller_identity``
#: hashes it with the code, and data sets name it (``vamos-sim collect``), so a data set of one
#: policy is not taken for another's.
make_policy_controller.artifact_sha256 = shipped_policy_identity()  # type: ignore[attr-defined]
