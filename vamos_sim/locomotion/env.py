"""``SpotVecEnv``: rsl-rl-lib 5.x ``VecEnv`` of the Spot-proxy on the curriculum grid.

A persistent batch of ``num_envs`` environments on the native batched engine
(``vamos_sim.sim.make_backend("native", ...)``, full-physics states plus solver warm starts
carried between steps). One policy step (50 Hz) is two steps of the perceptive trot (100 Hz,
2 physics steps of 5 ms each); the action, a residual on the trot's command and joint targets
(``vamos_sim.robots.residual.split_action``), is held over both.
Environments that fall, leave the grid, diverge or time out are reset individually, anywhere
on a tile of their curriculum level (``curriculum.Curriculum``). Friction and payload differ
per model bucket (``RandomizationConfig``); pushes kick the base's planar velocity.

Observations: ``{"policy": (N, OBS_DIM), "critic": (N, OBS_DIM + CRITIC_EXTRA)}`` float32
(``vamos_sim.robots.observations.OBS_LAYOUT``); ``extras["time_outs"]`` (N,) bool,
``extras["log"]`` scalars.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass

import mujoco
import numpy as np
import torch
from numpy.typing import NDArray
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from vamos_sim.data.labels import along_command, fell, map_bounds, off_map, stalled
from vamos_sim.locomotion.commands import Commands
from vamos_sim.locomotion.config import EnvConfig
from vamos_sim.locomotion.curriculum import Curriculum
from vamos_sim.locomotion.rewards import RewardInputs, reward_terms, total_reward
from vamos_sim.locomotion.tiles import build_grid
from vamos_sim.robots import SPOT_JOINTS, DefaultPosePD, LocomotionState, SpotController, get_robot
from vamos_sim.robots.addresses import actuator_ids
from vamos_sim.robots.gait import roll_pitch
from vamos_sim.robots.gait_terrain import terrain_from_model
from vamos_sim.robots.observations import (
    CRITIC_EXTRA,
    base_yaw,
    height_scan,
    policy_observation,
)
from vamos_sim.robots.residual import (
    NUM_ACTIONS,
    TrotDriver,
    joint_offsets,
    offset_command,
    split_action,
)
from vamos_sim.sim import initial_qpos, make_backend, make_initial_state, make_scene

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Terminations:
    """Why episodes end this step, each (N,) bool."""

    fell: NDArray[np.bool_]
    """A failure: fell, stalled or touched the ground with the body (charged the termination
    reward); never where the physics diverged."""
    stalled: NDArray[np.bool_]
    """The stall rule held (part of ``fell``)."""
    off_map: NDArray[np.bool_]
    """The base left the grid less ``terminations.off_map_margin_m`` (a time-out)."""
    time_out: NDArray[np.bool_]
    """The episode ended without failing: its time is up, it left the grid, or the physics
    diverged (bootstrapped by PPO, ``extras["time_outs"]``, where not also ``fell``)."""


class SpotVecEnv(VecEnv):
    """The training environment (see the module docstring). Close it when done."""

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg = cfg
        self.num_envs = n = cfg.num_envs
        self.num_actions = NUM_ACTIONS
        self.max_episode_length = cfg.max_episode_length
        self.device = "cpu"
        self.episode_length_buf = torch.zeros(n, dtype=torch.long)
        self.rng = np.random.default_rng(cfg.seed)
        self.spec = get_robot("spot")
        self.grid = build_grid(cfg.curriculum)
        self.scene = make_scene(self.grid.terrain, self.spec)
        self.model = self.scene.model
        # The ground as the physics sees it (hfield data are normalised to [0, 1] in float32).
        self.terrain, self.origin = terrain_from_model(self.model)
        self._lay = self.scene.layout
        self._view = SpotController(self.model, DefaultPosePD())
        self._act = actuator_ids(self.model, SPOT_JOINTS)
        self._lo = self.model.actuator_ctrlrange[self._act, 0].copy()
        self._hi = self.model.actuator_ctrlrange[self._act, 1].copy()
        self._kp = self.model.actuator_gainprm[self._act, 0].copy()
        self._kv = -self.model.actuator_biasprm[self._act, 2].copy()
        self._tau_max = np.abs(self.model.actuator_forcerange[self._act, 1]).copy()
        self.trot = TrotDriver(self.terrain, self.origin, n)
        # Commands at least this fast take the policy's command offsets (0: every command).
        stand = self.trot.gait.config.stand_speed
        self._offset_above = stand if cfg.offset_when_walking else 0.0
        self._stand_above = stand if cfg.stand_with_trot else 0.0
        self._sub_steps = round(cfg.policy_dt / self.trot.control_dt)
        self._nsub = round(self.trot.control_dt / float(self.model.opt.timestep))
        self.curriculum = Curriculum(self.grid, cfg.curriculum, n, self.rng)
        self.commands = Commands(cfg.commands, n, self.rng)
        self._init_buckets()
        self.states = np.zeros((n, self._lay.nstate))
        self.warm = np.zeros((n, self.model.nv))
        self.actions = np.zeros((n, NUM_ACTIONS))
        self.last_actions = np.zeros((n, NUM_ACTIONS))
        self._last_qd = np.zeros((n, 12))
        self._start_xy = np.zeros((n, 2))
        self._cmd_disp = np.zeros((n, 2))
        self._push_t = np.zeros(n)
        self._obs: TensorDict | None = None
        self.total_env_steps = 0
        self._reset_rows(np.arange(n))
        self._obs = self._observe(self._state())

    # --- model buckets: friction and payload ---------------------------------------------------

    def _init_buckets(self) -> None:
        k = self.cfg.randomization.num_buckets
        self._bucket_rows = np.array_split(np.arange(self.num_envs), k)
        self._models = [copy.deepcopy(self.model) for _ in range(k)]
        self._backends = [
            make_backend("native", m, num_threads=self.cfg.num_threads, max_batch=max(1, len(r)))
            for m, r in zip(self._models, self._bucket_rows, strict=True)
        ]
        self._base_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "base")
        self._base_mass = float(self.model.body_mass[self._base_id])
        self.friction = np.ones(self.num_envs)
        self.payload = np.zeros(self.num_envs)
        self.randomize()

    def randomize(self) -> None:
        """Draw new friction and payload for every bucket (called between iterations)."""
        r = self.cfg.randomization
        for m, rows in zip(self._models, self._bucket_rows, strict=True):
            f = float(self.rng.uniform(*r.friction))
            p = float(self.rng.uniform(*r.payload_kg))
            m.geom_friction[:, 0] = f  # every geom: MuJoCo takes the larger of a pair
            m.body_mass[self._base_id] = self._base_mass + p
            self.friction[rows], self.payload[rows] = f, p

    # --- VecEnv --------------------------------------------------------------------------------

    def get_observations(self) -> TensorDict:
        """The current observations (``policy`` and ``critic`` groups)."""
        assert self._obs is not None
        return self._obs

    def step(
        self, actions: torch.Tensor
    ) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, object]]:
        """Apply (N, 15) residual actions (``residual.split_action``) for one policy step: the
        terms below, in order (actions, physics, terminations, rewards, resets and logging)."""
        a = self._actions(actions)
        ctrl, ok = self._simulate(a)
        self._cmd_disp += self.commands.world[:, :2] * self.cfg.policy_dt
        self.episode_length_buf += 1
        self.total_env_steps += self.num_envs
        self._push()
        st = self._state()
        term = self._terminations(st, ok)
        reward, scaled = self._rewards(st, ctrl, a, term.fell)
        reward = np.where(ok, reward, 0.0)
        self.last_actions = a.copy()
        self._last_qd = st.joint_vel.copy()
        done = term.fell | term.time_out
        rows = np.flatnonzero(done)
        if len(rows):
            xy = st.base_pos[rows, :2] - np.asarray(self.origin)
            self.curriculum.update(
                rows,
                np.linalg.norm(xy - self._start_xy[rows], axis=1),
                np.linalg.norm(self._cmd_disp[rows], axis=1),
                term.fell[rows],
                self.commands.steered[rows],
            )
            self._reset_rows(rows)
        self._obs = self._observe(self._state())
        extras = {"time_outs": torch.as_tensor(term.time_out & ~term.fell), "log": {}}
        extras["log"] = self._log(scaled, term)
        return (
            self._obs,
            torch.as_tensor(reward, dtype=torch.float32),
            torch.as_tensor(done),
            extras,
        )

    # --- the terms of a step -------------------------------------------------------------------

    def _actions(self, actions: torch.Tensor) -> NDArray[np.float64]:
        """(N, 15) actions as the env applies them: clipped to +-``action_clip``, NaN -> 0."""
        clip = self.cfg.action_clip
        a = np.clip(actions.detach().cpu().numpy().astype(np.float64), -clip, clip)
        a = np.nan_to_num(a)
        self.actions = a
        return a

    def _simulate(self, a: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Hold ``a`` over the policy step's trot steps; returns (last (N, nu) controls, (N,)
        physics stayed finite)."""
        cfg = self.cfg
        ok = np.ones(self.num_envs, dtype=bool)
        dq, dcmd = split_action(a, cfg.action_scale, cfg.command_scale)
        ctrl = np.zeros((self.num_envs, self.model.nu))
        for _ in range(self._sub_steps):
            st = self._state()
            cmd = self.commands.body_command(base_yaw(st))
            applied = joint_offsets(dq, cmd, self._stand_above)
            cmd = offset_command(cmd, dcmd, self._offset_above)
            targets = self.trot.targets(st, cmd) + applied
            ctrl = np.zeros((self.num_envs, self.model.nu))
            ctrl[:, self._act] = np.clip(targets, self._lo, self._hi)
            ok &= self._physics(ctrl)
            self.commands.advance(self.trot.control_dt)
        return ctrl, ok

    def _terminations(self, st: LocomotionState, ok: NDArray[np.bool_]) -> Terminations:
        """The labels' rules (``vamos_sim.data.labels``) with ``cfg.terminations``, plus body
        contact (``min_base_height_m``); the fall's speed test waits ``fall_vz_grace_s``."""
        cfg, rules = self.cfg, self.cfg.terminations
        vz = self.states[:, self._lay.qvel][:, 2]
        early = self.episode_length_buf.numpy() * cfg.policy_dt < cfg.fall_vz_grace_s
        roll, pitch = roll_pitch(st.projected_gravity).T
        ground = self.terrain.height_at(st.base_pos[:, :2] - np.asarray(self.origin))
        down = fell(np.where(early, np.inf, vz), roll, pitch, rules)
        down |= st.base_pos[:, 2] - ground < cfg.min_base_height_m
        wc = self.commands.world[:, :2]
        world_v = self.states[:, self._lay.qvel][:, :2]
        stall = stalled(
            along_command(world_v, wc),
            self.commands.since_onset,
            rules,
            command_speed=np.linalg.norm(wc, axis=1),
        )
        xy = st.base_pos[:, :2] - np.asarray(self.origin)
        left = off_map(xy, map_bounds(self.terrain.size, rules))
        time_out = (self.episode_length_buf.numpy() >= self.max_episode_length) | left | ~ok
        return Terminations(
            fell=(down | stall) & ok, stalled=stall, off_map=left, time_out=time_out
        )

    def _rewards(
        self,
        st: LocomotionState,
        ctrl: NDArray[np.float64],
        a: NDArray[np.float64],
        fell: NDArray[np.bool_],
    ) -> tuple[NDArray[np.float64], dict[str, NDArray[np.float64]]]:
        """(N,) reward of the step and its scaled terms (``rewards.total_reward``)."""
        cfg = self.cfg
        yaw = base_yaw(st)
        qd = st.joint_vel
        tau = np.clip(
            self._kp * (ctrl[:, self._act] - st.joint_pos) - self._kv * qd,
            -self._tau_max,
            self._tau_max,
        )
        world_v = self.states[:, self._lay.qvel][:, :3]
        c, s = np.cos(yaw), np.sin(yaw)
        heading_v = np.column_stack(
            [
                c * world_v[:, 0] + s * world_v[:, 1],
                -s * world_v[:, 0] + c * world_v[:, 1],
                world_v[:, 2],
            ]
        )
        inputs = RewardInputs(
            command=self.commands.body_command(yaw),
            lin_vel=heading_v,
            ang_vel=st.ang_vel_body,
            projected_gravity=st.projected_gravity,
            torques=tau,
            joint_acc=(qd - self._last_qd) / cfg.policy_dt,
            action=a,
            last_action=self.last_actions,
            fell=fell,
        )
        terms = reward_terms(inputs, cfg.rewards.tracking_sigma, cfg.rewards.progress_cap_mps)
        return total_reward(terms, cfg.rewards, cfg.policy_dt)

    def _log(self, scaled: dict[str, NDArray[np.float64]], term: Terminations) -> dict[str, float]:
        """The step's scalars for rsl-rl's logger (rewards, levels, fall and stall rates)."""
        log_info = {f"Episode_Reward/{k}": float(v.mean()) for k, v in scaled.items()}
        log_info["Curriculum/mean_level"] = float(self.curriculum.levels.mean())
        log_info["Episode/fall_rate"] = float(term.fell.mean())
        log_info["Episode/stall_rate"] = float(term.stalled.mean())
        kinds = self.curriculum.kinds
        for name in dict.fromkeys(self.grid.kinds):  # a kind may fill several columns
            mine = np.isin(kinds, [k for k, n in enumerate(self.grid.kinds) if n == name])
            log_info[f"Curriculum/level_{name}"] = float(self.curriculum.levels[mine].mean())
            log_info[f"Episode/fall_rate_{name}"] = float(term.fell[mine].mean())
        return log_info

    def close(self) -> None:
        """Shut the physics threads down."""
        for b in self._backends:
            b.close()

    # --- pieces --------------------------------------------------------------------------------

    def _state(self) -> LocomotionState:
        lay = self._lay
        return self._view.state(self.states[:, lay.qpos], self.states[:, lay.qvel], 0.0)

    def _physics(self, ctrl: NDArray[np.float64]) -> NDArray[np.bool_]:
        ok = np.ones(self.num_envs, dtype=bool)
        for backend, rows in zip(self._backends, self._bucket_rows, strict=True):
            new, warm, good = backend.step(
                self.states[rows], self.warm[rows], ctrl[rows], self._nsub
            )
            good &= np.isfinite(ctrl[rows]).all(axis=1)
            self.states[rows[good]] = new[good]
            self.warm[rows[good]] = warm[good]
            ok[rows] = good
        self.total_physics_steps = (
            getattr(self, "total_physics_steps", 0) + self.num_envs * self._nsub
        )
        return ok

    def _push(self) -> None:
        r = self.cfg.randomization
        t = self.episode_length_buf.numpy() * self.cfg.policy_dt
        due = np.flatnonzero((r.push_vel > 0) & (t >= self._push_t))
        if len(due):
            v0 = self._lay.qvel.start + self.scene.base_qvel
            self.states[due, v0 : v0 + 2] += self.rng.uniform(
                -r.push_vel, r.push_vel, (len(due), 2)
            )
            self._push_t[due] = t[due] + r.push_interval_s

    def _reset_rows(self, rows: NDArray[np.intp]) -> None:
        """New episodes for ``rows``: a start anywhere on its tile, a command, fresh buffers."""
        xy, yaw = self.curriculum.sample_starts(rows)
        qpos = np.asarray(
            initial_qpos(self.model, self.terrain, self.spec, xy[:, 0], xy[:, 1], yaw)
        ).reshape(len(rows), self.model.nq)
        q0 = self.scene.base_qpos
        qpos[:, q0 : q0 + 2] += np.asarray(self.origin)
        self.states[rows] = make_initial_state(self.model, qpos)
        self.warm[rows] = 0.0
        self.actions[rows] = 0.0
        self.last_actions[rows] = 0.0
        self._last_qd[rows] = 0.0
        self._start_xy[rows] = xy
        self._cmd_disp[rows] = 0.0
        self._push_t[rows] = self.rng.uniform(
            1.0, self.cfg.randomization.push_interval_s, len(rows)
        )
        self.episode_length_buf[torch.as_tensor(rows)] = 0
        self.commands.reset(rows, yaw)
        self.trot.reset_rows(rows)

    def _observe(self, st: LocomotionState) -> TensorDict:
        yaw = base_yaw(st)
        ground = height_scan(self.terrain, self.origin, st.base_pos, yaw)
        cmd = self.commands.body_command(yaw)
        args = (st, cmd, self.actions, self.trot.phase, ground)
        noisy = policy_observation(
            *args, noise_scale=self.cfg.randomization.obs_noise, rng=self.rng
        )
        clean = policy_observation(*args)
        extra = np.column_stack([self.friction, self.payload / 5.0]).astype(np.float32)
        assert extra.shape[1] == CRITIC_EXTRA
        return TensorDict(
            {
                "policy": torch.from_numpy(noisy),
                "critic": torch.from_numpy(np.concatenate([clean, extra], axis=1)),
            },
            batch_size=[self.num_envs],
        )
