"""Closed-loop runs, batched: many runs of one scenario stepped together through the engine.

``run_batch(scenario, robot, proposer, affordance, cfg)`` makes ``cfg.runs`` runs for each
selection mode (``"with"``: the candidates re-ranked by the robot's affordance model, greedy;
``"without"``: the planner's first candidate), on the same seeds (run i starts from the same
jittered pose with the same proposer seed in both modes), all ``runs x modes`` environments in
one batch of the engine's native backend (one physics step call per control step for all).

Each run: the robot is placed at its start and held still for ``RobotSpec.settle_s`` (as
``label_rollouts`` does), then the state machine (``statemachine.py``) plans, tracks and
rotates. Interventions (the paper's): after a fall (roll or pitch past 45 deg, the base leaving
the map, diverged physics) or when stuck (the base moved less than ``stuck_m`` in
``stuck_window_s`` while tracking), the robot is put back at the last waypoint it reached (or its
start), facing the goal, and settles again; the next fall or stall after ``max_interventions``
ends the run as failed. A run that has not reached the goal after ``timeout_s`` (3 min) is a
time-out. Progress (``vamos_sim.logs.progress``) counts simulated seconds over the batch: each
run up to its time-out, a run that ends adding the rest of its time-out at once.

**Observers.** Inside ``with observe(obs):`` every ``run_batch`` tells ``obs`` (a
:class:`RunObserver`) what it does: the batch's scene and jobs, each run's base pose every 0.5 s,
every planning step (the candidates in pixels and in the world, their scores, the choice, the
elevation map) and the results. ``vamos_sim.viz`` records rerun recordings this way, without an
argument threaded through ``bench`` and its report; nothing is observed outside such a block.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import logging
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.errors import check_field
from vamos_sim.logs import progress
from vamos_sim.nav.drivers import make_driver
from vamos_sim.nav.proposer import PlannerView, Proposer
from vamos_sim.nav.scenarios import Scenario
from vamos_sim.nav.sensing import SensingConfig, camera_rig, elevation_map, euler, robot_pose
from vamos_sim.nav.statemachine import StateMachine, StateMachineConfig
from vamos_sim.planner import Affordance, rerank
from vamos_sim.robots import RobotSpec, get_robot
from vamos_sim.sim import initial_qpos, make_backend, make_initial_state, standable
from vamos_sim.sim.engine import state_layout, substeps
from vamos_sim.sim.scene import build_scene
from vamos_sim.terrain import Terrain

log = logging.getLogger(__name__)

Selection = Literal["with", "without"]
MODES: tuple[Selection, ...] = ("with", "without")


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """One batch of closed-loop runs."""

    runs: int = 10
    """Runs per selection mode (>= 1)."""
    seed: int = 0
    """Seed of the runs' start jitter and planner samples (the scene's own seed is separate)."""
    modes: tuple[Selection, ...] = MODES
    """Selection modes run side by side: ``"with"`` and/or ``"without"`` modulation."""
    timeout_s: float = 180.0
    """Time-out of a run after its settle phase, seconds (the paper's 3 minutes)."""
    max_interventions: int = 2
    """Automatic resets allowed per run; the next fall or stall fails it."""
    stuck_window_s: float = 8.0
    """Stall test window, seconds."""
    stuck_m: float = 0.3
    """Least distance the base must cover in the window while tracking, metres."""
    fall_tilt_deg: float = 45.0
    """Roll or pitch past this is a fall, degrees (the labels' threshold)."""
    sensing: SensingConfig = field(default_factory=SensingConfig)
    """The elevation map's size, noise and unknown cells."""
    replan_s: float = 20.0
    """Re-plan after this long on one plan, seconds."""
    map_margin_m: float = 1.0
    """Candidates are cut this far inside the elevation map's edge before scoring, metres (the
    affordance crop reaching past the map sees unknown cells there)."""
    num_threads: int | None = None
    """Native backend threads (None: one per CPU)."""

    def __post_init__(self) -> None:
        check_field(
            int(self.runs) == self.runs and self.runs >= 1, "runs", "an integer >= 1", self.runs
        )
        check_field(
            bool(self.modes) and all(m in MODES for m in self.modes),
            "modes",
            f"a non-empty subset of {MODES}",
            self.modes,
        )
        for name in ("timeout_s", "stuck_window_s", "stuck_m", "replan_s"):
            v = getattr(self, name)
            unit = "metres" if name == "stuck_m" else "seconds"
            check_field(math.isfinite(v) and v > 0, name, f"a number > 0 ({unit})", v)
        check_field(
            int(self.max_interventions) == self.max_interventions and self.max_interventions >= 0,
            "max_interventions",
            "an integer >= 0",
            self.max_interventions,
        )


@dataclass(kw_only=True, eq=False)
class RunResult:
    """The outcome of one run. Times in seconds of the run itself (settle phases excluded)."""

    run: int
    """Run index (same index = same seed in both modes)."""
    mode: Selection
    """Selection mode."""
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
    offered: list[list[str]] = field(default_factory=list)
    """Per planning step, the labels of the candidates offered."""
    chosen: list[str] = field(default_factory=list)
    """Per planning step, the label of the candidate chosen."""
    scores: list[list[float]] = field(default_factory=list)
    """Per planning step, the affordance score of each candidate (both modes: the model is
    evaluated either way, only the choice differs)."""
    events: list[tuple[float, str]] = field(default_factory=list)
    """(time, what) for interventions and the end."""
    path: list[tuple[float, float]] = field(default_factory=list)
    """Base (x, y) every 0.5 s, metres, world frame."""


@dataclass(frozen=True, kw_only=True, eq=False)
class PlanStep:
    """One planning step as an observer sees it."""

    view: PlannerView
    """What the planner was given (camera rig, robot pose, goal in the world and in pixels)."""
    pixel_paths: list[NDArray[np.float64]]
    """Every candidate proposed, (k, 2) pixels (u, v), in the planner's order."""
    labels: list[str]
    """Per proposed candidate, its route (``"mistake"`` for a planner mistake)."""
    keep: list[int]
    """Indices into ``pixel_paths`` of the candidates that reached the ground and were scored."""
    candidates: list[NDArray[np.float64]]
    """Per scored candidate, (k, 2) world (x, y) metres, from the robot's position."""
    scores: NDArray[np.float64]
    """(len(candidates),) affordance score of each, in [0, 1]."""
    chosen: int
    """Index into ``candidates`` of the one taken (this run's selection mode)."""
    heights: NDArray[np.float32]
    """(rows, cols) the robot's elevation map, metres (NaN: unknown)."""
    origin: NDArray[np.float64]
    """(2,) world (x, y) of the elevation map's corner, metres."""


class RunObserver(Protocol):
    """What :func:`run_batch` reports inside :func:`observe` (job ``k`` runs ``jobs[k]``)."""

    def start(self, scenario: Scenario, robot: str, jobs: Sequence[tuple[Selection, int]]) -> None:
        """A batch begins: its scene, robot and (mode, run) jobs."""

    def pose(self, k: int, t: float, qpos: NDArray[np.float64]) -> None:
        """Job ``k``'s generalised position at run time ``t`` s (every 0.5 s)."""

    def plan(self, k: int, t: float, step: PlanStep) -> None:
        """Job ``k`` planned at run time ``t`` s."""

    def end(self, results: Sequence[RunResult]) -> None:
        """The batch ended; ``results[k]`` is job ``k``'s."""


_OBSERVER: contextvars.ContextVar[RunObserver | None] = contextvars.ContextVar(
    "vamos_sim_nav_observer", default=None
)


@contextlib.contextmanager
def observe(observer: RunObserver) -> Iterator[RunObserver]:
    """Report every :func:`run_batch` inside this block to ``observer`` (module docstring)."""
    token = _OBSERVER.set(observer)
    try:
        yield observer
    finally:
        _OBSERVER.reset(token)


def _candidates_world(
    view: PlannerView, pixel_paths: list[NDArray[np.float64]]
) -> tuple[list[NDArray[np.float64]], list[int]]:
    """Unproject pixel paths onto the heightfield; keep each path's leading valid points that
    lead away from the robot (at least 2)."""
    out, keep = [], []
    here = np.array([view.pose.x, view.pose.y])
    for i, uv in enumerate(pixel_paths):
        pts, ok = view.rig.unproject_to_ground(uv, view.terrain, view.pose)
        n = len(ok) if ok.all() else int(np.argmin(ok))
        # A hidden point's pixel lands on what hides it, nearer than the points before: drop
        # every point that is not farther from the robot than all before it.
        d = np.hypot(*(pts[:n, :2] - here).T)
        ahead = d > np.maximum.accumulate(np.concatenate([[0.0], d[:-1]]))
        if ahead.sum() >= 2:
            out.append(pts[:n][ahead, :2])
            keep.append(i)
    return out, keep


def run_batch(
    scenario: Scenario,
    robot: str,
    proposer: Proposer,
    affordance: Affordance,
    cfg: RunConfig,
) -> list[RunResult]:
    """``cfg.runs`` runs per mode of ``robot`` in ``scenario`` (module docstring), in one batch.
    Returns results ordered mode by mode, run by run."""
    spec = get_robot(robot)
    model = build_scene(scenario.terrain, spec)
    if model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or model.jnt_qposadr[0] != 0:
        raise ValueError("the robot's free joint must come first in the scene")
    terrain = scenario.terrain
    rig = camera_rig(robot)
    lay = state_layout(model)
    jobs = [(mode, i) for mode in cfg.modes for i in range(cfg.runs)]
    n = len(jobs)
    starts = np.empty((cfg.runs, 3))
    for i in range(cfg.runs):
        r = np.random.default_rng([cfg.seed, i, 0])
        dp, dyaw = scenario.start_jitter
        jitter = np.array([*r.uniform(-dp, dp, 2), r.uniform(-dyaw, dyaw)])
        starts[i] = np.asarray(scenario.start) + jitter
    qpos0 = np.asarray(
        initial_qpos(model, terrain, spec, starts[:, 0], starts[:, 1], starts[:, 2])
    ).reshape(cfg.runs, model.nq)
    states = make_initial_state(model, np.stack([qpos0[i] for _, i in jobs]))
    warm = np.zeros((n, model.nv))
    drivers = [make_driver(model, spec) for _ in range(n)]
    dt = drivers[0].control_dt
    nsub = substeps(model, dt)
    smc = StateMachineConfig(
        track_m=scenario.track_m, replan_s=cfg.replan_s, goal_m=scenario.goal_tolerance_m
    )
    machines = [StateMachine(scenario.goals, smc) for _ in range(n)]
    rngs = [np.random.default_rng([cfg.seed, i, 1]) for _, i in jobs]
    map_rngs = [np.random.default_rng([cfg.seed, i, 2]) for _, i in jobs]
    results = [RunResult(run=i, mode=m) for m, i in jobs]
    settle_steps = max(0, round(spec.settle_s / dt))
    settle_left = np.full(n, settle_steps)
    hist: list[list[tuple[float, NDArray[np.float64]]]] = [[] for _ in range(n)]
    t_run = np.zeros(n)  # seconds since the first settle ended
    active = np.ones(n, dtype=bool)
    tilt = math.radians(cfg.fall_tilt_deg)
    sx, sy = terrain.size
    for k in range(n):
        drivers[k].reset(states[k, lay.qpos])
    ctrl = np.zeros((n, model.nu))
    steps = 0
    obs = _OBSERVER.get()
    if obs is not None:
        obs.start(scenario, robot, jobs)
    # Progress in simulated seconds over the batch: each run counts up to its time-out, a run
    # that ends counts the rest of it at once; so the bar moves (with a time left) while all the
    # runs are still going, as they do together to the end for a slow robot.
    budget = math.ceil(n * cfg.timeout_s)
    bar = progress(budget, desc=f"bench {scenario.name}/{robot} ({n} runs)", unit="sim-s")
    with bar, make_backend("native", model, num_threads=cfg.num_threads, max_batch=n) as phys:
        while active.any():
            for k in np.flatnonzero(active).tolist():
                q, v = states[k, lay.qpos], states[k, lay.qvel]
                drv, sm, res = drivers[k], machines[k], results[k]
                if settle_left[k] > 0:
                    drv.command(q, "hold")
                    ctrl[k] = drv(q, v)
                    continue
                t = t_run[k]
                xy = q[:2].copy()
                yaw, pitch, roll = euler(q)
                if steps % max(1, round(0.5 / dt)) == 0:
                    res.path.append((float(xy[0]), float(xy[1])))
                    if obs is not None:
                        obs.pose(k, float(t), q)
                if res.choice == "none":
                    for name, (x0, x1, y0, y1) in scenario.regions.items():
                        if x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1:
                            res.choice = name
                            break
                seen: dict[str, NDArray[np.float64]] = {}

                def in_view(
                    q: NDArray[np.float64] = q,
                    sm: StateMachine = sm,
                    seen: dict[str, NDArray[np.float64]] = seen,
                ) -> bool:
                    pose = robot_pose(terrain, q)
                    g = np.clip(np.array(sm.goal), 0, [sx - 1e-6, sy - 1e-6])
                    guv, front = rig.project(np.array([[*sm.goal, terrain.height_at(g)]]), pose)
                    seen["uv"] = guv[0]
                    return bool(front[0] and rig.camera.in_image(guv)[0])

                act = sm.update(t, xy, yaw, in_view)
                if act.mode == "plan":
                    view = PlannerView(
                        rig=rig,
                        pose=robot_pose(terrain, q),
                        goal_world=sm.goal,
                        goal_pixel=seen["uv"],
                        terrain=terrain,
                        routes=scenario.routes,
                    )
                    notify = None if obs is None else functools.partial(obs.plan, k, float(t))
                    chosen = _plan(
                        view, proposer, affordance, res, cfg, map_rngs[k], rngs[k], notify
                    )
                    if chosen is None:
                        sm.plan_failed(t)
                    else:
                        sm.set_plan(t, chosen)
                    act = sm.update(t, xy, yaw, True)
                if act.mode == "done":
                    _finish(res, active, k, t, "goal")
                    continue
                if act.mode in ("plan", "hold"):  # "plan": the plan was reached at once
                    drv.command(q, "hold")
                elif act.mode == "rotate":
                    drv.command(q, "rotate", turn=act.turn)
                else:
                    drv.command(q, "track", waypoints=act.waypoints)
                ctrl[k] = drv(q, v)
                # Falls, stalls, time-out.
                pitch_roll_bad = abs(pitch) > tilt or abs(roll) > tilt
                off = not (0.3 < xy[0] < sx - 0.3 and 0.3 < xy[1] < sy - 0.3)
                hist[k].append((t, xy))
                while hist[k] and hist[k][0][0] < t - cfg.stuck_window_s:
                    hist[k].pop(0)
                if act.mode == "rotate":
                    hist[k].clear()  # turning in place is not a stall
                stuck = (
                    len(hist[k]) > 1
                    and hist[k][0][0] <= t - cfg.stuck_window_s + 2 * dt
                    and float(np.hypot(*(xy - hist[k][0][1]))) < cfg.stuck_m
                )
                if pitch_roll_bad or off or stuck:
                    why = "stuck" if stuck else "fall"
                    if res.interventions >= cfg.max_interventions:
                        _finish(res, active, k, t, why)
                        continue
                    res.interventions += 1
                    res.events.append((float(t), f"intervention ({why})"))
                    _put_back(model, terrain, spec, states, warm, k, sm, starts[jobs[k][1]])
                    drv.reset(states[k, lay.qpos])
                    sm.restart(t)
                    hist[k].clear()
                    settle_left[k] = settle_steps
                    ctrl[k] = drv(states[k, lay.qpos], states[k, lay.qvel])
                elif t >= cfg.timeout_s:
                    _finish(res, active, k, t, "timeout")
            rows = np.flatnonzero(active)
            if not len(rows):
                break
            new, new_warm, ok = phys.step(states[rows], warm[rows], ctrl[rows], nsub)
            states[rows], warm[rows] = new, new_warm
            for k in rows[~ok].tolist():  # diverged physics: a fall, put back
                res = results[k]
                if res.interventions >= cfg.max_interventions:
                    _finish(res, active, k, t_run[k], "fall")
                    continue
                res.interventions += 1
                res.events.append((float(t_run[k]), "intervention (diverged)"))
                _put_back(model, terrain, spec, states, warm, k, machines[k], starts[jobs[k][1]])
                drivers[k].reset(states[k, lay.qpos])
                settle_left[k] = settle_steps
            settling = settle_left[rows] > 0
            settle_left[rows[settling]] -= 1
            t_run[rows[~settling]] += dt
            steps += 1
            if steps % 10 == 0:
                done_s = np.where(active, np.minimum(t_run, cfg.timeout_s), cfg.timeout_s).sum()
                bar.update(max(0, min(budget, int(done_s)) - bar.n))
        bar.update(budget - bar.n)
    for k, res in enumerate(results):
        res.plans = machines[k].plans
    if obs is not None:
        obs.end(results)
    return results


def _finish(res: RunResult, active: NDArray[np.bool_], k: int, t: float, cause: str) -> None:
    res.success = cause == "goal"
    res.cause = cause
    res.time_s = float(t)
    res.events.append((float(t), cause))
    active[k] = False


def _plan(
    view: PlannerView,
    proposer: Proposer,
    affordance: Affordance,
    res: RunResult,
    cfg: RunConfig,
    map_rng: np.random.Generator,
    rng: np.random.Generator,
    notify: Callable[[PlanStep], None] | None = None,
) -> NDArray[np.float64] | None:
    """One planning step: propose, unproject, score, choose. Returns (k, 2) world waypoints."""
    prop = proposer.propose(view, rng)
    world, keep = _candidates_world(view, prop.pixel_paths)
    if not world:
        return None
    here = np.array([view.pose.x, view.pose.y])
    heights, origin = elevation_map(view.terrain, here, cfg.sensing, map_rng)
    # Only what the map holds can be scored (rerank scores points off the map 0): each candidate
    # is cut where it leaves the map, less a margin; and scored from where the robot stands,
    # since it drives that first stretch too.
    size = heights.shape[0] * view.terrain.cell_size
    world = [_inside(w, origin, size, cfg.map_margin_m) for w in world]
    cands = [np.vstack([here, w]) - origin for w in world]
    rr = rerank(cands, affordance, heights, view.terrain.cell_size, mode="greedy")
    pick = rr.chosen if res.mode == "with" else 0
    res.offered.append([prop.labels[i] for i in keep])
    res.chosen.append(prop.labels[keep[pick]])
    res.scores.append([round(float(s), 4) for s in rr.scores])
    if notify is not None:
        notify(
            PlanStep(
                view=view,
                pixel_paths=prop.pixel_paths,
                labels=prop.labels,
                keep=keep,
                candidates=[np.vstack([here, w]) for w in world],
                scores=np.asarray(rr.scores, dtype=np.float64),
                chosen=int(pick),
                heights=heights,
                origin=np.asarray(origin, dtype=np.float64),
            )
        )
    return world[pick]


def _inside(
    path: NDArray[np.float64], origin: NDArray[np.float64], size: float, margin: float
) -> NDArray[np.float64]:
    """The leading points of a (k, 2) world path inside the map square (at least the first)."""
    p = path - origin
    ok = np.all((p >= margin) & (p <= size - margin), axis=1)
    n = len(ok) if ok.all() else max(1, int(np.argmin(ok)))
    return path[:n]


def _put_back(
    model: mujoco.MjModel,
    terrain: Terrain,
    spec: RobotSpec,
    states: NDArray[np.float64],
    warm: NDArray[np.float64],
    k: int,
    sm: StateMachine,
    start: NDArray[np.float64],
) -> None:
    """Place robot k at the last waypoint it reached (else an earlier one, else its start) where
    it can stand (``sim.standable``), facing the current goal or as near that as it can."""
    spots = [*reversed(sm.reached), (float(start[0]), float(start[1]))]
    g = sm.goal
    q = None
    for x, y in spots:
        face = math.atan2(g[1] - y, g[0] - x)
        yaws = face + np.radians([0, 30, -30, 60, -60, 90, -90, 180])
        qs = np.asarray(initial_qpos(model, terrain, spec, np.full(8, x), np.full(8, y), yaws))
        ok = standable(model, terrain, qs, robot=spec)
        if ok.any():
            q = qs[int(np.argmax(ok))]
            break
    if q is None:  # nowhere standable: the start, as the run began
        q = np.asarray(initial_qpos(model, terrain, spec, start[0], start[1], start[2]))
    states[k] = make_initial_state(model, q[None])[0]
    warm[k] = 0.0
