"""Gymnasium environments of the closed-loop scenarios: one step = one planning decision.

    import gymnasium as gym
    env = gym.make("vamos_sim.nav.envs:vamos_sim/CrossEmbodiment-Hound-v0")   # or after
    import vamos_sim.nav.envs                                                   # (registers)
    env = gym.make("vamos_sim/Nav-v0", scenario="my-scene.json", robot="hound",
                   proposer="scripted")                     # any scenario: a name or a file
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(0)    # follow candidate 0

Importing this module registers ``vamos_sim/Nav-v0`` (keyword arguments ``scenario``: a
built-in name or a scenario file, a value ending in ``.json``, as ``bench --scenario`` takes;
``robot``; ``proposer``: ``"sampler"`` (told no routes; the default for a file) or
``"scripted"`` (along the scene's routes; the default for a built-in); ``scene_seed``: a
built-in's seed) and every built-in scenario x robot as ``vamos_sim/<Scenario>-<Robot>-v0``
(``CrossEmbodiment``, ``ObstacleFilter``, ``CourseCorridor`` ...; ``Hound``, ``Spot``), the
gymnasium convention; ``vamos_sim.nav`` itself does not import it. Both are :class:`NavEnv`;
the scene and its proposer are ``bench``'s (``scenario_file.load_scenario``, ``proposer_for``:
the planner at the scene's temperature and mistake rate).

Observation (a ``Dict``): ``goal`` (2,) the goal in normalised image coordinates (u / width,
v / height; outside [0, 1] when out of view; clipped to [-4, 4]); ``candidates`` (P, 5, 2) the
planner's candidate pixel paths, normalised the same way (unused rows 0);
``candidate_mask`` (P,) which rows hold a candidate; ``elevation`` (64, 64) the 16 m x 16 m map
around the robot on 0.25 m cells, metres relative to the ground under the robot (unknown: 0);
``elevation_known`` (64, 64) 1 where known. Row = y, column = x of the world, the robot at the
centre.

The candidates of a decision are rows 0..n-1 (n >= 1: the planner's samples whose pixel path
reaches the ground ahead, in its order, at most P). ``candidate_mask`` (P,) int8: 1 for each row
the agent may take; 0 for the empty rows after the candidates, everywhere once the episode has
ended (no decision pending), and, with a minimum score (``min_score > 0``), for every candidate
below it (**masked out**: its pixels are still in ``candidates``). The score is ``bench``'s
(``candidates.plan_step``: the affordance model's minimum along the candidate times its reach,
the share of the route to the goal it covers), by the robot's shipped model or ``affordance``;
``info["scores"]`` holds it per row (None without a minimum). A decision always has a row at 1:
when no candidate reaches the minimum after sampling again, the env does not ask the agent; the
episode turns to look, then holds and plans again (``episode.LOOK``), as ``bench`` with
modulation does, and may stall. With ``min_score = 0`` (the default) every candidate that can be
walked onto the ground is offered, whatever an affordance model would score it.

Action: ``Discrete(P)``, the row of the candidate to follow. An action outside the space
(``99``, ``-1``, ``1.5``) or on a row whose mask entry is 0 raises ``ValueError`` naming the
valid rows (nothing is stepped); with an all-zero mask (the episode has ended) the action is not
used. ``env.action_space.sample()`` draws among the current candidates (the mask of the last
observation); ``sample(mask=...)`` as in gymnasium. :meth:`NavEnv.step_path` gives a pixel path
of one's own instead (refused below the minimum score). The robot (its default controller,
physics) then tracks the path's first m waypoints, re-plans after 20 s, rotates while the goal
is out of view, until the next decision.
Reward 1 on reaching the goal, -1 on a fall or a stall (no interventions here), else 0;
``truncated`` at the time-out.

The episode is ``bench``'s (``vamos_sim.nav.episode``: an ``EpisodeBatch`` of one, the same
settle phase, state machine, driver, termination rules and time-out, with
``max_interventions = 0``); only the decision differs: the episode waits at each planning step
and the agent's action decides it. The candidates are those ``bench`` scores
(``candidates.ground_candidates``: walked onto the ground, cut 1 m inside the 16 m map), and
the randomness is a run's: ``reset(seed=s)`` starts run 0 of seed ``s`` (its start jitter and
planner samples drawn as ``bench --seed s`` draws its run 0's), each ``reset()`` after it the
next run of that seed; so following candidate 0 at every decision reproduces ``bench``'s run
without modulation on the same seed (with ``max_interventions = 0`` and no minimum: the
minimum is modulation's, and does not apply to ``bench`` without it).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from vamos_sim.nav.candidates import MAP_MARGIN_M, PlanningStep, plan_step
from vamos_sim.nav.episode import LOOK, EpisodeBatch, run_rng, run_start
from vamos_sim.nav.proposer import PATH_POINTS, PlannerView, Proposal
from vamos_sim.nav.rules import EpisodeConfig
from vamos_sim.nav.scenario_file import default_proposer, load_scenario, proposer_for
from vamos_sim.nav.scenarios import SCENARIOS, Scenario
from vamos_sim.nav.sensing import SensingConfig, elevation_map
from vamos_sim.planner import Affordance
from vamos_sim.robots import get_robot, robots

MAX_CANDIDATES = 8
"""Rows of the ``candidates`` observation."""
MAP_CELLS = 64
"""Cells per side of the ``elevation`` observation (16 m / 0.25 m)."""


class CandidateSpace(spaces.Discrete):
    """``Discrete(P)`` whose ``sample()`` (no mask given) draws among the rows of the last
    observation's ``candidate_mask`` (``current_mask``: every row until the first one)."""

    def __init__(self, n: int) -> None:
        super().__init__(n)
        self.current_mask = np.ones(n, np.int8)

    def sample(
        self, mask: NDArray[np.int8] | None = None, probability: NDArray[np.int8] | None = None
    ) -> np.int64:
        if mask is None and probability is None and self.current_mask.any():
            mask = self.current_mask
        return super().sample(mask=mask, probability=probability)


class NavEnv(gym.Env[dict[str, NDArray[Any]], int]):
    """One scenario, one robot (module docstring)."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium's convention)

    def __init__(
        self,
        scenario: str | Scenario,
        robot: str,
        *,
        proposer: str | None = None,
        scene_seed: int | None = None,
        timeout_s: float = 180.0,
        stuck_window_s: float = 8.0,
        stuck_m: float = 0.3,
        min_score: float = 0.0,
        affordance: str | Affordance | None = None,
    ) -> None:
        """scenario: a built-in name, a scenario file (``.json``) or a ``Scenario``; robot: a
        registered robot; proposer: ``"sampler"`` or ``"scripted"`` (``scenario_file.proposer_for``;
        default ``default_proposer``'s: the sampler for a file, the scripted planner for a
        built-in or a ``Scenario`` with routes); scene_seed:
        a built-in's seed (default 0; a file is one scene: refused with one); ``reset(seed)``
        seeds the start jitter and the planner; timeout_s: episode time-out, seconds;
        stuck_window_s, stuck_m: the stall test (``EpisodeConfig``); min_score: the least score a
        candidate needs to be offered (``EpisodeConfig.min_score``; 0: none, the module
        docstring); affordance: what scores them when there is a minimum, a model directory or
        an ``Affordance`` (default: the robot's shipped model)."""
        if scene_seed is not None and not (isinstance(scenario, str) and scenario in SCENARIOS):
            raise ValueError(
                f"scene_seed={scene_seed!r} builds a built-in scenario from a seed; "
                f"{scenario if isinstance(scenario, str) else scenario.name!r} is one scene "
                '(a file\'s "seed" key): drop scene_seed'
            )
        if isinstance(scenario, Scenario):
            self.scenario = scenario
        else:
            self.scenario = load_scenario(scenario, 0 if scene_seed is None else scene_seed)
        if proposer is None:
            routed = any(not r.mistake for r in self.scenario.routes)
            if isinstance(scenario, Scenario):
                proposer = "scripted" if routed else "sampler"
            else:
                proposer = default_proposer(scenario)
        self.proposer = proposer_for(self.scenario, proposer)
        self.robot = robot
        self.timeout_s, self.stuck_window_s, self.stuck_m = timeout_s, stuck_window_s, stuck_m
        self.episode_config = EpisodeConfig(
            timeout_s=timeout_s,
            stuck_window_s=stuck_window_s,
            stuck_m=stuck_m,
            max_interventions=0,
            min_score=min_score,
        )
        self.affordance: Affordance | None = None
        if min_score > 0:
            if affordance is None or isinstance(affordance, str):
                from vamos_sim import affordance as aff

                self.affordance = aff.load(affordance or robot, robot=robot)
            else:
                self.affordance = affordance
        self.sensing = SensingConfig()
        self.batch = EpisodeBatch(
            self.scenario, get_robot(robot), self.episode_config, 1, num_threads=1
        )
        self.scene, self.rig = self.batch.scene, self.batch.rig
        p = MAX_CANDIDATES
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {
                "goal": spaces.Box(-4.0, 4.0, (2,), np.float32),
                "candidates": spaces.Box(0.0, 1.0, (p, PATH_POINTS, 2), np.float32),
                "candidate_mask": spaces.MultiBinary(p),
                "elevation": spaces.Box(-50.0, 50.0, (MAP_CELLS, MAP_CELLS), np.float32),
                "elevation_known": spaces.MultiBinary([MAP_CELLS, MAP_CELLS]),
            }
        )
        self._actions = CandidateSpace(p)
        self.action_space = self._actions  # type: ignore[assignment]
        self._world: list[NDArray[np.float64]] = []
        self._labels: list[str] = []
        self._pixels: list[NDArray[np.float64]] = []
        self._usable = np.zeros(0, dtype=bool)
        self._scores: list[float] | None = None
        self._seed: int | None = None
        self._run = 0

    # --- gymnasium API ------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        """``seed``: run 0 of this seed (module docstring); None: the next run of the last
        seed (the first time: a seed drawn from gymnasium's ``np_random``)."""
        super().reset(seed=seed)
        if seed is not None or self._seed is None:
            self._seed = int(seed) if seed is not None else int(self.np_random.integers(2**31))
            self._run = 0
        else:
            self._run += 1
        start = run_start(self.scenario, self._seed, self._run)
        self._planner_rng = run_rng(self._seed, self._run, "planner")
        self._map_rng = run_rng(self._seed, self._run, "map")
        self.batch.reset(start[None])
        outcome = self._advance()
        return self._observe(), {"outcome": outcome, **self._info()}

    def step(
        self, action: int
    ) -> tuple[dict[str, NDArray[Any]], float, bool, bool, dict[str, Any]]:
        p = MAX_CANDIDATES
        if isinstance(action, bool | np.bool_) or not self.action_space.contains(action):
            raise ValueError(
                f"action {action!r} is outside the action space Discrete({p}): give the row "
                f"0..{p - 1} of a candidate whose candidate_mask entry is 1"
            )
        a = int(action)
        if self._world:
            if a >= len(self._world) or not self._usable[a]:
                raise ValueError(
                    f"action {a} is masked out: candidate_mask[{a}] is 0 (rows "
                    f"{_rows(self._usable)} hold this decision's candidates"
                    f"{self._below_min(a)}); give one of those, e.g. env.action_space.sample()"
                )
            self.batch.decide(0, self._world[a])
        outcome = self._advance()
        reward = {"goal": 1.0, "fall": -1.0, "stuck": -1.0}.get(outcome, 0.0)
        terminated = outcome in ("goal", "fall", "stuck")
        truncated = outcome == "timeout"
        return (
            self._observe(),
            reward,
            terminated,
            truncated,
            {"outcome": outcome, "t": self.t, **self._info()},
        )

    def step_path(
        self, pixel_path: NDArray[np.float64]
    ) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Follow a (k, 2) pixel path of one's own (pixels of the current image)."""
        path = np.asarray(pixel_path, dtype=np.float64)
        given = _Given(Proposal(pixel_paths=[path], labels=["given"]))
        step = self._plan(self.batch.view(0), given, resample=False)
        if not step.candidates.world:
            raise ValueError(
                "step_path: the pixel path does not reach the ground ahead of the robot (fewer "
                "than 2 of its points land on the terrain, leading away); give pixels of the "
                "ground in the current image"
            )
        if self._world and not step.usable[0]:
            assert step.scores is not None
            raise ValueError(
                f"step_path: the path scores {step.scores[0]:.3f}, below min_score "
                f"{self.episode_config.min_score} (it is not executed); give another, or a row "
                "whose candidate_mask entry is 1"
            )
        if self._world:  # at a decision: this path is the choice
            self._take(step)
        return self.step(0)

    def close(self) -> None:
        self.batch.close()

    # --- internals ----------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Run time of the episode, seconds (settle phase excluded)."""
        return float(self.batch.t[0])

    @property
    def q(self) -> NDArray[np.float64]:
        return self.batch.qpos(0)

    @property
    def qv(self) -> NDArray[np.float64]:
        return self.batch.qvel(0)

    def _plan(self, view: PlannerView, proposer: Any, *, resample: bool = True) -> PlanningStep:
        """``bench``'s planning step (``candidates.plan_step``) on this env's proposer (or
        ``proposer``), seeds, sensing and minimum."""
        cfg = self.episode_config
        return plan_step(
            view,
            proposer,
            self._planner_rng,
            sensing=self.sensing,
            map_margin_m=MAP_MARGIN_M,
            affordance=self.affordance,
            map_rng=self._map_rng,
            min_score=cfg.min_score,
            resample_rounds=cfg.resample_rounds if resample else 0,
        )

    def _take(self, step: PlanningStep) -> None:
        """The decision pending: ``step``'s candidates (the first ``MAX_CANDIDATES``)."""
        cands, p = step.candidates, MAX_CANDIDATES
        self._world, self._labels = cands.world[:p], cands.labels[:p]
        self._pixels, self._usable = cands.pixel_paths[:p], step.usable[:p]
        self._scores = (
            None if step.scores is None else [round(float(s), 4) for s in step.scores[:p]]
        )

    def _advance(self) -> str:
        """Simulate until the next decision; returns ``plan``, ``goal``, ``fall``, ``stuck`` or
        ``timeout``. On ``plan``, ``self._world`` holds the candidates (at least one usable)."""
        batch = self.batch
        self._world = []  # no decision pending until one comes: the mask is all 0
        while batch.running[0]:
            if not len(batch.step()):
                continue
            step = self._plan(batch.view(0), self.proposer)
            if step.candidates.world and step.usable[:MAX_CANDIDATES].any():
                self._take(step)
                return "plan"
            # Nothing to offer: none on the ground (a plan failure) or, with a minimum, none at
            # it after sampling again (turn to look, then a plan failure), as bench decides.
            batch.decide(0, LOOK if step.min_score > 0 else None)
        return batch.results[0].cause

    def _info(self) -> dict[str, Any]:
        pending = bool(self._world)
        return {
            "labels": list(self._labels),
            "scores": list(self._scores) if pending and self._scores is not None else None,
        }

    def _below_min(self, a: int) -> str:
        if a >= len(self._world) or self._scores is None:
            return ""
        return (
            f"; row {a} scores {self._scores[a]}, below min_score {self.episode_config.min_score}"
        )

    def _observe(self) -> dict[str, NDArray[Any]]:
        cam = self.rig.camera
        size = np.array([cam.width, cam.height], dtype=np.float64)
        q = self.q
        uv, _ = self.batch.goal_pixel(q, self.batch.machines[0].goal)
        cands = np.zeros((MAX_CANDIDATES, PATH_POINTS, 2), np.float32)
        mask = np.zeros(MAX_CANDIDATES, np.int8)
        if self._world:
            for i, p in enumerate(self._pixels):
                cands[i, : len(p)] = np.clip(p / size, 0.0, 1.0)
                mask[i] = int(self._usable[i])
        self._actions.current_mask = mask.copy()  # what sample() draws among
        t = self.scenario.terrain
        here = q[:2]
        h, _ = elevation_map(t, here, SensingConfig())
        k = round(0.25 / t.cell_size)
        n = MAP_CELLS * k
        h = h[:n, :n].reshape(MAP_CELLS, k, MAP_CELLS, k)
        known = np.isfinite(h).all(axis=(1, 3))
        ground = float(t.height_at(np.clip(here, 0, np.asarray(t.size) - 1e-6)))
        mean = np.nan_to_num(h).mean(axis=(1, 3))
        elev = np.where(known, mean - ground, 0.0).astype(np.float32)
        goal = np.clip(np.nan_to_num(uv / size, nan=-4.0), -4.0, 4.0).astype(np.float32)
        return {
            "goal": goal,
            "candidates": cands,
            "candidate_mask": mask,
            "elevation": np.clip(elev, -50.0, 50.0),
            "elevation_known": np.asarray(known, dtype=np.int8),
        }


class _Given:
    """A proposer of one given proposal (``step_path``)."""

    def __init__(self, proposal: Proposal) -> None:
        self.proposal = proposal

    def propose(self, view: PlannerView, rng: np.random.Generator) -> Proposal:
        return self.proposal


def _rows(usable: NDArray[np.bool_]) -> str:
    """The usable rows, ``0..n-1`` when they are the first n, else listed."""
    rows = np.flatnonzero(usable).tolist()
    if rows == list(range(len(rows))) and len(rows) > 1:
        return f"0..{len(rows) - 1}"
    return ", ".join(str(r) for r in rows)


def _camel(name: str) -> str:
    return "".join(p.capitalize() for p in name.split("-"))


NAV_ID = "vamos_sim/Nav-v0"
"""The id of every scenario, built-in or file: ``gym.make(NAV_ID, scenario=..., robot=...)``."""


def env_ids() -> list[str]:
    """Every registered id: ``NAV_ID``, then ``vamos_sim/<Scenario>-<Robot>-v0`` for every
    built-in scenario and registered robot."""
    return [NAV_ID] + [f"vamos_sim/{_camel(s)}-{_camel(r)}-v0" for s in SCENARIOS for r in robots()]


def register_envs() -> None:
    """Register ``NAV_ID`` and every built-in scenario x registered robot with gymnasium
    (idempotent; call it again after ``vamos_sim.robots.reload_robots`` to add a newly
    installed plugin's)."""
    if NAV_ID not in gym.registry:
        gym.register(id=NAV_ID, entry_point="vamos_sim.nav.envs:NavEnv", max_episode_steps=500)
    for s in SCENARIOS:
        for r in robots():
            env_id = f"vamos_sim/{_camel(s)}-{_camel(r)}-v0"
            if env_id not in gym.registry:
                gym.register(
                    id=env_id,
                    entry_point="vamos_sim.nav.envs:NavEnv",
                    kwargs={"scenario": s, "robot": r},
                    max_episode_steps=500,
                )


register_envs()
