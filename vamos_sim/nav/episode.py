"""The closed-loop episode, once: a batch of episodes stepped together through one native engine.

Each episode: the robot is placed at its start and held still for ``RobotSpec.settle_s`` (as
``label_rollouts`` does), then the state machine (``statemachine.py``) plans, tracks and
rotates, the robot's driver (``RobotSpec.make_driver``) turning each command into controls.
Interventions (the paper's): after a fall (roll or pitch past ``fall_tilt_deg``, the base within
``off_map_margin_m`` of the terrain's edge, diverged physics) or when stuck (the base moved less
than ``stuck_m`` in ``stuck_window_s`` while tracking or holding; turning (each ``TURNED_RAD``
of it while rotating) clears the
history), the robot is put back where its base stood at the last waypoint it reached at least
``PUT_BACK_CLEAR_M`` from where it failed (or its start), facing the goal,
and settles again; the next fall or stall after ``max_interventions`` ends the episode as
failed (``"fall"`` or ``"stuck"``). An episode that has not reached the goal after ``timeout_s``
is a time-out. The rules and their config are ``rules.py``'s (``vamos_sim.data.labels``'
predicates with the loop's own ``LabelConfig``).

The decision of a planning step is the caller's. :meth:`EpisodeBatch.step` advances every
episode by one control step; an episode whose state machine asks for a plan *waits* there (no
physics, no time passes for it) with its :class:`~vamos_sim.nav.proposer.PlannerView`, until
:meth:`EpisodeBatch.decide` gives it the chosen waypoints, :data:`LOOK` (no candidate reached
the minimum score, ``EpisodeConfig.min_score``, after sampling again: it turns to look, the
state machine's looks, and plans again; once the stretch's looks are spent, a plan failure) or
None (nothing usable: a plan failure, it holds and plans again). A run whose every candidate
stays below the minimum thus looks, then holds; holding, it stalls (``stuck_window_s``), is put
back and, after ``max_interventions``, ends ``stuck``: it never drives a path scored below the
minimum. Given a
``decide`` callable, ``step`` asks it for every waiting episode at once and goes on in the same
control step (``bench``: propose, score, pick; ``runner.run_batch``, a batch of many); without
one, ``step`` returns the waiting episodes and the caller decides when it likes (the gymnasium
env, a batch of one, returns the candidates to its agent and resumes with its choice).

One control step, for the whole batch, in named stages:

1. **sense**: every running episode on its clock updates its state machine (path samples every
   0.5 s, the path-choice region); a planning step waits; the goal ends the episode;
2. **decide**: waiting episodes get their plan (``decide``), if the caller gave one;
3. **act**: each acting episode's driver computes its controls (settling ones hold);
4. **terminations**: on the state the step starts from, for every episode at once, with array
   operations (``rules.terminations``: the stall history a ring of positions, ``fell``,
   ``off_map``, ``stalled``); then the time-outs;
5. **interventions**: a failed episode is put back (or ends);
6. **physics**: one call of the native backend for every acting episode; diverged physics is a
   fall, put back after the step;
7. **clocks**: settle counters count down, run clocks count up by ``control_dt``.

What is still per-episode Python each control step: the state machines (``StateMachine.update``),
the drivers (``NavDriver.command`` and ``__call__``, batch size 1), the goal's projection into the
camera and the path and region bookkeeping; the termination tests, the stall history, the
clocks and the physics are the batch's arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from vamos_sim.data.labels import map_bounds
from vamos_sim.nav.drivers import make_driver
from vamos_sim.nav.proposer import PlannerView
from vamos_sim.nav.rules import EpisodeConfig, StallHistory, terminations
from vamos_sim.nav.scenarios import Scenario
from vamos_sim.nav.sensing import camera_rig, euler, robot_pose
from vamos_sim.nav.statemachine import Action, StateMachine, StateMachineConfig
from vamos_sim.robots import RobotSpec
from vamos_sim.robots.frames import wrap_angle, yaw_of
from vamos_sim.sim import make_backend, make_initial_state, make_scene
from vamos_sim.sim.engine import substeps

PATH_EVERY_S = 0.5
"""Seconds between samples of ``EpisodeResult.path`` (and the observers' poses)."""
PUT_BACK_TURNS_DEG = (0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0, 180.0)
"""Headings tried when putting a robot back, degrees from facing the goal, in order."""
TURNED_RAD = 0.1
"""A rotating episode's stall history is cleared each time it has turned this far, radians
(turning in place is not a stall; a rotation that does not turn is)."""
PUT_BACK_CLEAR_M = 1.0
"""A put-back goes where the base stood at least this far from where it failed, metres, when it
stood anywhere that far (``EpisodeBatch.placement``)."""
LOOK: Final = "look"
"""A planning step's decision when no candidate reached the minimum score (module docstring)."""
Decision = NDArray[np.float64] | Literal["look"] | None
"""What a planning step decides: (m, 2) world waypoints (metres) to track, :data:`LOOK`, or None
(nothing usable)."""


@dataclass(kw_only=True, eq=False)
class EpisodeResult:
    """The outcome of one episode. Times in seconds of the run itself (settle phases excluded)."""

    success: bool = False
    """Reached the goal within the time-out."""
    cause: str = "running"
    """``goal``, ``timeout``, ``fall`` or ``stuck`` (what ended a failed run)."""
    interventions: int = 0
    """Automatic resets."""
    time_s: float = 0.0
    """Duration of the run."""
    choice: str = "none"
    """First path-choice region the base entered (``Scenario.regions``), or ``none``."""
    plans: int = 0
    """Planning steps that chose a candidate."""
    below_min: int = 0
    """Planning steps at which no candidate reached the minimum score (:data:`LOOK`)."""
    looks: int = 0
    """Looks turned (the state machine's) after such steps."""
    events: list[tuple[float, str]] = field(default_factory=list)
    """(time, what) for interventions and the end."""
    path: list[tuple[float, float]] = field(default_factory=list)
    """Base (x, y) every 0.5 s, metres, world frame."""


class Decide(Protocol):
    """A planning step's decision: episode ``k`` at run time ``t`` s sees ``view``; returns the
    (m, 2) world waypoints to track (metres), :data:`LOOK` (none reached the minimum score) or
    None (no usable candidate: hold, plan again)."""

    def __call__(self, k: int, t: float, view: PlannerView) -> Decision: ...


class PoseObserver(Protocol):
    """Told episode ``k``'s generalised position at run time ``t`` s, every ``PATH_EVERY_S``."""

    def __call__(self, k: int, t: float, qpos: NDArray[np.float64]) -> None: ...


def run_start(scenario: Scenario, seed: int, run: int) -> NDArray[np.float64]:
    """(3,) the start (x m, y m, yaw rad) of run ``run`` of ``seed``: the scenario's start with
    its jitter drawn from ``default_rng([seed, run, 0])`` (both faces of the loop)."""
    r = np.random.default_rng([seed, run, 0])
    dp, dyaw = scenario.start_jitter
    return np.asarray(scenario.start, dtype=np.float64) + np.array(
        [*r.uniform(-dp, dp, 2), r.uniform(-dyaw, dyaw)]
    )


def run_rng(seed: int, run: int, stream: Literal["planner", "map"]) -> np.random.Generator:
    """Run ``run`` of ``seed``'s generator of the planner's samples (``default_rng([seed, run,
    1])``) or of the elevation map's noise (``[seed, run, 2]``)."""
    return np.random.default_rng([seed, run, 1 if stream == "planner" else 2])


class EpisodeBatch:
    """``n`` episodes of one robot in one scenario, stepped together (module docstring).

    ``episodes`` (default: ``scenario`` for each) gives each episode a scenario of its own on the
    batch's terrain (its goals, routes, regions, ``track_m`` and goal tolerance): the worlds of a
    ``bench --worlds`` family, tiled on one terrain, run as one batch.

    ``scene``: the robot on the scenario's terrain (``sim.Scene``: model, spec, terrain, state
    layout, base addresses), built once for the batch.
    Arrays, one row per episode: ``t`` (n,) run time, seconds (settle phases excluded);
    ``settle_left`` (n,) settle control steps left; ``steps`` (n,) control steps simulated;
    ``running`` (n,) not ended; ``waiting`` (n,) at a planning step, awaiting :meth:`decide`;
    ``states`` (n, nstate) the engine's states; ``history`` the stall rings. Per episode:
    ``machines[k]`` its state machine, ``drivers[k]`` its driver, ``results[k]`` its result.
    Use as a context manager (it holds the engine's threads), :meth:`reset` before stepping.
    """

    def __init__(
        self,
        scenario: Scenario,
        spec: RobotSpec,
        cfg: EpisodeConfig,
        n: int,
        *,
        num_threads: int | None = None,
        episodes: Sequence[Scenario] | None = None,
    ) -> None:
        self.scenario, self.cfg, self.n = scenario, cfg, int(n)
        self.episodes = list(episodes) if episodes is not None else [scenario] * self.n
        if len(self.episodes) != self.n or any(
            e.terrain is not scenario.terrain for e in self.episodes
        ):
            raise ValueError(
                f"episodes: give one scenario per episode ({self.n}), each on the batch's "
                "terrain (the same Terrain object as scenario.terrain)"
            )
        self.scene = make_scene(scenario.terrain, spec)
        model = self.scene.model
        if self.scene.base_qpos != 0 or self.scene.base_qvel != 0:
            raise ValueError("the robot's free joint must come first in the scene")
        self.rig = camera_rig(spec.name)
        self.labels = cfg.labels
        self.bounds = map_bounds(scenario.terrain.size, self.labels)
        self.drivers = [make_driver(model, spec) for _ in range(self.n)]
        self.control_dt = float(self.drivers[0].control_dt)
        self.nsub = substeps(model, self.control_dt)
        self.settle_steps = max(0, round(spec.settle_s / self.control_dt))
        self.machine_configs = [
            StateMachineConfig(track_m=e.track_m, replan_s=cfg.replan_s, goal_m=e.goal_tolerance_m)
            for e in self.episodes
        ]
        self.on_pose: PoseObserver | None = None
        self._path_every = max(1, round(PATH_EVERY_S / self.control_dt))
        self.phys = make_backend("native", model, num_threads=num_threads, max_batch=self.n)
        self.reset(np.tile(np.asarray(scenario.start, dtype=np.float64), (self.n, 1)))

    def __enter__(self) -> EpisodeBatch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the engine."""
        self.phys.close()

    # --- the episodes ---------------------------------------------------------------------
    def reset(
        self, starts: NDArray[np.float64], results: Sequence[EpisodeResult] | None = None
    ) -> None:
        """New episodes from ``starts`` ((n, 3) x m, y m, yaw rad, world frame), settling first;
        ``results[k]`` (default fresh ``EpisodeResult``\\ s) is filled in as episode ``k`` runs."""
        n, model = self.n, self.scene.model
        self.starts = np.asarray(starts, dtype=np.float64).reshape(n, 3).copy()
        s = self.starts
        qpos0 = np.asarray(self.scene.initial_qpos(s[:, 0], s[:, 1], s[:, 2]))
        self.states = make_initial_state(model, qpos0.reshape(n, model.nq))
        self.warm = np.zeros((n, model.nv))
        self.ctrl = np.zeros((n, model.nu))
        self.machines = [
            StateMachine(e.goals, c)
            for e, c in zip(self.episodes, self.machine_configs, strict=True)
        ]
        self.results = list(results) if results is not None else [EpisodeResult() for _ in range(n)]
        if len(self.results) != n:
            raise ValueError(f"results: give one per episode ({n}), got {len(self.results)}")
        self.t = np.zeros(n)
        self.settle_left = np.full(n, self.settle_steps, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.running = np.ones(n, dtype=bool)
        self.waiting = np.zeros(n, dtype=bool)
        self.history = StallHistory(n, self.cfg.stuck_window_s, self.control_dt)
        self._turn_yaw = np.zeros(n)  # yaw at a rotating episode's last clear of its history
        self._acts: list[Action | None] = [None] * n  # sensed this step, not yet acted on
        self._views: list[PlannerView | None] = [None] * n
        for k in range(n):
            self.drivers[k].reset(self.qpos(k))

    def qpos(self, k: int) -> NDArray[np.float64]:
        """(nq,) episode ``k``'s generalised position (a copy)."""
        return np.array(self.states[k, self.scene.layout.qpos])

    def qvel(self, k: int) -> NDArray[np.float64]:
        """(nv,) episode ``k``'s generalised velocity (a copy)."""
        return np.array(self.states[k, self.scene.layout.qvel])

    def view(self, k: int) -> PlannerView:
        """What the planner sees of episode ``k`` now (at a planning step: the view it waits
        with)."""
        pending = self._views[k]
        if pending is not None:
            return pending
        q = self.qpos(k)
        goal = self.machines[k].goal
        return self._view(k, q, goal, self.goal_pixel(q, goal)[0])

    def goal_pixel(
        self, qpos: NDArray[np.float64], goal: tuple[float, float]
    ) -> tuple[NDArray[np.float64], bool]:
        """((2,) pixels (u, v) of ``goal`` on the ground, whether it is inside the image) for
        the robot at ``qpos``."""
        terrain = self.scene.terrain
        sx, sy = terrain.size
        g = np.clip(np.array(goal), 0.0, [sx - 1e-6, sy - 1e-6])
        uv, front = self.rig.project(
            np.array([[*goal, terrain.height_at(g)]]), robot_pose(terrain, qpos)
        )
        return uv[0], bool(front[0] and self.rig.camera.in_image(uv)[0])

    def placement(self, k: int) -> NDArray[np.float64]:
        """(nq,) where episode ``k`` is put back: where its base stood when it reached its last
        waypoint at least ``PUT_BACK_CLEAR_M`` from where it failed (else the last nearer one,
        else its start; a robot stuck at a wall is not put back against it), where it can stand
        (``sim.standable``), facing its current goal or as near that as it can
        (``PUT_BACK_TURNS_DEG``); nowhere standable: its start pose, as the episode began."""
        sm, start = self.machines[k], self.starts[k]
        turns = np.radians(PUT_BACK_TURNS_DEG)
        g = sm.goal
        here = self.qpos(k)[:2]
        back = list(reversed(sm.reached))
        clear = [p for p in back if math.hypot(p[0] - here[0], p[1] - here[1]) >= PUT_BACK_CLEAR_M]
        near = [p for p in back if p not in clear]
        for x, y in [*clear, *near, (float(start[0]), float(start[1]))]:
            yaws = math.atan2(g[1] - y, g[0] - x) + turns
            xs, ys = np.full(len(turns), x), np.full(len(turns), y)
            qs = np.asarray(self.scene.initial_qpos(xs, ys, yaws))
            ok = self.scene.standable(qs)
            if ok.any():
                return qs[int(np.argmax(ok))]
        return np.asarray(self.scene.initial_qpos(start[0], start[1], start[2]))

    # --- one control step -----------------------------------------------------------------
    def step(self, decide: Decide | None = None) -> NDArray[np.int64]:
        """One control step of every running episode (module docstring). Returns the episodes
        waiting at a planning step (none when ``decide`` is given)."""
        on_clock = self.running & ~self.waiting & (self.settle_left == 0)
        for k in np.flatnonzero(on_clock).tolist():
            if self._acts[k] is None:
                self._sense(k)
        if decide is not None:
            for k in np.flatnonzero(self.waiting).tolist():
                view = self._views[k]
                assert view is not None
                self.decide(k, decide(k, float(self.t[k]), view))
        acting = self.running & ~self.waiting
        moving = acting & (self.settle_left == 0)
        rotating = np.zeros(self.n, dtype=bool)
        for k in np.flatnonzero(acting).tolist():
            act = self._acts[k] if moving[k] else Action("hold")
            self._acts[k] = None
            assert act is not None
            rotating[k] = act.mode == "rotate"
            self._command(k, act)
        self._terminate(moving, rotating)
        self._simulate(np.flatnonzero(acting & self.running))
        return np.flatnonzero(self.waiting)

    def decide(self, k: int, waypoints: Decision) -> None:
        """Episode ``k``'s plan at its planning step: (m, 2) world waypoints, metres, of which
        it tracks the first ``Scenario.track_m``; :data:`LOOK`: no candidate reached the
        minimum score (it turns to look, then plans again; its looks spent, as None); None: no
        usable candidate (it holds for ``StateMachineConfig.retry_s``, then plans again). It
        acts on it at the next step."""
        if not self.waiting[k]:
            raise ValueError(f"episode {k} is not at a planning step: nothing to decide")
        sm, t, res = self.machines[k], float(self.t[k]), self.results[k]
        q = self.qpos(k)
        yaw, _, _ = euler(q)
        if isinstance(waypoints, str):
            if waypoints != LOOK:
                raise ValueError(f"decide: give waypoints, {LOOK!r} or None, got {waypoints!r}")
            res.below_min += 1
            if sm.look(t, q[:2], yaw):
                res.looks += 1
            else:
                sm.plan_failed(t)
        elif waypoints is None:
            sm.plan_failed(t)
        else:
            sm.set_plan(t, waypoints)
            res.plans = sm.plans
        self.waiting[k], self._views[k] = False, None
        self._acted_on(k, sm.update(t, q[:2].copy(), yaw, True))

    def _sense(self, k: int) -> None:
        q = self.qpos(k)
        xy = q[:2].copy()
        yaw, _, _ = euler(q)
        t, res, sm = float(self.t[k]), self.results[k], self.machines[k]
        if self.steps[k] % self._path_every == 0:
            res.path.append((float(xy[0]), float(xy[1])))
            if self.on_pose is not None:
                self.on_pose(k, t, q)
        if res.choice == "none":
            for name, (x0, x1, y0, y1) in self.episodes[k].regions.items():
                if x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1:
                    res.choice = name
                    break
        seen: list[NDArray[np.float64]] = []

        def in_view() -> bool:
            uv, ok = self.goal_pixel(q, sm.goal)
            seen.append(uv)
            return ok

        act = sm.update(t, xy, yaw, in_view)
        if act.mode == "plan":
            self._views[k] = self._view(k, q, sm.goal, seen[-1])
            self.waiting[k] = True
        else:
            self._acted_on(k, act)

    def _view(
        self, k: int, q: NDArray[np.float64], goal: tuple[float, float], uv: NDArray[np.float64]
    ) -> PlannerView:
        return PlannerView(
            rig=self.rig,
            pose=robot_pose(self.scene.terrain, q),
            goal_world=goal,
            goal_pixel=uv,
            terrain=self.scene.terrain,
            routes=self.episodes[k].routes,
        )

    def _acted_on(self, k: int, act: Action) -> None:
        if act.mode == "done":
            self._end(k, "goal")
        else:
            self._acts[k] = act

    def _command(self, k: int, act: Action) -> None:
        q, drv = self.qpos(k), self.drivers[k]
        if act.mode == "rotate":
            drv.command(q, "rotate", turn=act.turn)
        elif act.mode == "track":
            drv.command(q, "track", waypoints=act.waypoints)
        else:  # hold; "plan" again right after a plan: it was reached at once
            drv.command(q, "hold")
        self.ctrl[k] = drv(q, self.qvel(k))

    def _terminate(self, moving: NDArray[np.bool_], rotating: NDArray[np.bool_]) -> None:
        """Steps 4 and 5 on the state this control step starts from."""
        q = self.states[:, self.scene.layout.qpos]
        self.history.push(np.flatnonzero(moving), q[moving, :2])
        # Turning is not a stall, but a turn that does not turn is (a car's tightest turn jammed
        # against a wall): a rotating episode's history is cleared each TURNED_RAD it turns.
        yaw = yaw_of(q[:, 3:7])
        turned = rotating & (np.abs(wrap_angle(yaw - self._turn_yaw)) >= TURNED_RAD)
        self.history.clear(np.flatnonzero(turned))
        self._turn_yaw = np.where(turned | ~rotating, yaw, self._turn_yaw)
        fall, off, stuck = terminations(
            xy=q[:, :2],
            vz=self.states[:, self.scene.layout.qvel][:, 2],
            quat=q[:, 3:7],
            history=self.history,
            labels=self.labels,
            bounds=self.bounds,
        )
        failed = moving & (fall | off | stuck)
        for k in np.flatnonzero(moving & ~failed & (self.t >= self.cfg.timeout_s)).tolist():
            self._end(k, "timeout")
        for k in np.flatnonzero(failed).tolist():
            why = "fall" if fall[k] else "off map" if off[k] else "stuck"
            if self._fail(k, why):
                self.drivers[k].command(self.qpos(k), "hold")
                self.ctrl[k] = self.drivers[k](self.qpos(k), self.qvel(k))

    def _simulate(self, rows: NDArray[np.int64]) -> None:
        """Steps 6 and 7: one physics call for ``rows``, their clocks, diverged physics."""
        if not len(rows):
            return
        new, warm, ok = self.phys.step(
            self.states[rows], self.warm[rows], self.ctrl[rows], self.nsub
        )
        self.states[rows], self.warm[rows] = new, warm
        settling = self.settle_left[rows] > 0
        self.settle_left[rows[settling]] -= 1
        self.t[rows[~settling]] += self.control_dt
        self.steps[rows] += 1
        for k in rows[~ok].tolist():  # put back after the step: it settles from the next one
            self._fail(k, "diverged")

    def _fail(self, k: int, why: str) -> bool:
        """A fall (``fall``, ``off map``, ``diverged``) or a stall (``stuck``): put back, True;
        or the last failure allowed passed, the episode ends, False."""
        res = self.results[k]
        t = float(self.t[k])
        if res.interventions >= self.cfg.max_interventions:
            self._end(k, "stuck" if why == "stuck" else "fall")
            return False
        res.interventions += 1
        res.events.append((t, f"intervention ({why})"))
        q = self.placement(k)
        self.states[k] = make_initial_state(self.scene.model, q[None])[0]
        self.warm[k] = 0.0
        self.drivers[k].reset(q)
        self.machines[k].restart(t)
        self.history.clear(np.array([k]))
        self.settle_left[k] = self.settle_steps
        self._acts[k] = None
        return True

    def _end(self, k: int, cause: str) -> None:
        res = self.results[k]
        t = float(self.t[k])
        res.success = cause == "goal"
        res.cause = cause
        res.time_s = t
        res.plans = self.machines[k].plans
        res.events.append((t, cause))
        self.running[k] = False
        self.waiting[k] = False
        self._acts[k] = None
        self._views[k] = None

    def run(self, decide: Decide) -> list[EpisodeResult]:
        """Step until every episode has ended, planning with ``decide``; the results."""
        while self.running.any():
            self.step(decide)
        return self.results
