"""Closed-loop runs, batched: many runs of one scenario stepped together through the engine.

``run_batch(scenario, robot, proposer, affordance, cfg)`` makes ``cfg.runs`` runs for each
selection mode (``"with"``: the candidates re-ranked by the robot's affordance model, greedy;
``"without"``: the planner's first candidate), on the same seeds (run i starts from the same
jittered pose with the same proposer seed in both modes: ``episode.run_start``, ``run_rng``),
all ``runs x modes`` episodes in one :class:`~vamos_sim.nav.episode.EpisodeBatch` (one physics
step call per control step for all). The episode itself (settle, state machine, interventions,
terminations, time-out) is ``episode.py``'s, shared with the gymnasium env; what is the
runner's is the planning step's decision, :class:`Chooser`: propose, walk the candidates onto
the ground and score them with the affordance model (``candidates.plan_step``, the env's too:
the covered minimum times the reach), pick by mode. With modulation a candidate below
``RunConfig.min_score`` is never picked: when none reaches it the step samples again, then
decides ``episode.LOOK`` (turn to look, then a plan failure); without modulation the minimum
does not apply (the baseline is the planner's first candidate, whatever its score).

Progress (``vamos_sim.logs.progress``) counts simulated seconds over the batch: each run up to
its time-out, a run that ends adding the rest of its time-out at once.

**Observers.** Inside ``with observe(obs):`` every ``run_batch`` tells ``obs`` (a
:class:`RunObserver`) what it does: the batch's scene and jobs, each run's base pose every 0.5 s,
every planning step (the candidates in pixels and in the world, their scores, the choice, the
elevation map) and the results. ``vamos_sim.viz`` records rerun recordings this way, without an
argument threaded through ``bench`` and its report; nothing is observed outside such a block.
"""

from __future__ import annotations

import contextlib
import contextvars
import logging
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from vamos_sim.errors import check_field
from vamos_sim.logs import progress
from vamos_sim.nav.candidates import MAP_MARGIN_M, plan_step
from vamos_sim.nav.episode import LOOK, Decision, EpisodeBatch, EpisodeResult, run_rng, run_start
from vamos_sim.nav.proposer import PlannerView, Proposer
from vamos_sim.nav.rules import EpisodeConfig
from vamos_sim.nav.scenarios import Scenario
from vamos_sim.nav.sensing import SensingConfig
from vamos_sim.planner import Affordance
from vamos_sim.robots import get_robot

log = logging.getLogger(__name__)

Selection = Literal["with", "without"]
MODES: tuple[Selection, ...] = ("with", "without")


@dataclass(frozen=True, kw_only=True)
class RunConfig(EpisodeConfig):
    """One batch of closed-loop runs: the episodes' rules (:class:`EpisodeConfig`: time-out,
    interventions, stall, fall and off-map tests, re-planning) and the batch's runs, modes and
    sensing."""

    runs: int = 10
    """Runs per selection mode (>= 1)."""
    seed: int = 0
    """Seed of the runs' start jitter and planner samples (the scene's own seed is separate)."""
    modes: tuple[Selection, ...] = MODES
    """Selection modes run side by side: ``"with"`` and/or ``"without"`` modulation."""
    sensing: SensingConfig = field(default_factory=SensingConfig)
    """The elevation map's size, noise and unknown cells."""
    map_margin_m: float = MAP_MARGIN_M
    """Candidates are cut this far inside the elevation map's edge before scoring, metres (the
    affordance crop reaching past the map sees unknown cells there)."""
    num_threads: int | None = None
    """Native backend threads (None: one per CPU)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_field(
            int(self.runs) == self.runs and self.runs >= 1, "runs", "an integer >= 1", self.runs
        )
        check_field(
            bool(self.modes) and all(m in MODES for m in self.modes),
            "modes",
            f"a non-empty subset of {MODES}",
            self.modes,
        )


@dataclass(kw_only=True, eq=False)
class RunResult(EpisodeResult):
    """The outcome of one run (:class:`EpisodeResult`) and its planning steps' choices."""

    run: int
    """Run index (same index = same seed in both modes)."""
    mode: Selection
    """Selection mode."""
    offered: list[list[str]] = field(default_factory=list)
    """Per planning step that chose a candidate, the labels of the candidates offered."""
    chosen: list[str] = field(default_factory=list)
    """Per planning step that chose a candidate, the label of the candidate chosen."""
    scores: list[list[float]] = field(default_factory=list)
    """Per planning step that chose a candidate, the score of each candidate (``plan_step``'s;
    both modes: the model is evaluated either way, only the choice differs)."""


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
    """(len(candidates),) score of each, in [0, 1] (``candidates.plan_step``'s: the covered
    minimum affordance times the reach)."""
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


class Chooser:
    """``bench``'s decision of a planning step (an ``episode.Decide``): propose, walk the
    candidates onto the ground, score them with the affordance model (sampling again below the
    minimum, with modulation), pick by each job's mode. Records each step that chose a candidate
    in the job's :class:`RunResult` and tells the observer."""

    def __init__(
        self,
        proposer: Proposer,
        affordance: Affordance,
        cfg: RunConfig,
        results: Sequence[RunResult],
        observer: RunObserver | None = None,
    ) -> None:
        self.proposer, self.affordance, self.cfg = proposer, affordance, cfg
        self.results, self.observer = results, observer
        self.rngs = [run_rng(cfg.seed, r.run, "planner") for r in results]
        self.map_rngs = [run_rng(cfg.seed, r.run, "map") for r in results]

    def __call__(self, k: int, t: float, view: PlannerView) -> Decision:
        """Job ``k``'s plan at run time ``t`` s: (m, 2) world waypoints, ``LOOK`` (with
        modulation, none reached ``cfg.min_score`` after sampling again) or None (none reached
        the ground; with a minimum, ``LOOK``)."""
        cfg, res = self.cfg, self.results[k]
        # The minimum is modulation's: without it the baseline is the planner's first candidate
        # whatever its score (the paper's), scored all the same for the record.
        min_score = cfg.min_score if res.mode == "with" else 0.0
        step = plan_step(
            view,
            self.proposer,
            self.rngs[k],
            sensing=cfg.sensing,
            map_margin_m=cfg.map_margin_m,
            affordance=self.affordance,
            map_rng=self.map_rngs[k],
            min_score=min_score,
            resample_rounds=cfg.resample_rounds,
        )
        cands, rr = step.candidates, step.ranked
        usable = step.usable
        if rr is None or not usable.any():
            return LOOK if min_score > 0 else None
        pick = int(np.argmax(np.where(usable, rr.scores, -1.0))) if res.mode == "with" else 0
        labels = cands.labels
        res.offered.append(labels)
        res.chosen.append(labels[pick])
        res.scores.append([round(float(s), 4) for s in rr.scores])
        if self.observer is not None:
            assert step.heights is not None
            here = np.array([view.pose.x, view.pose.y])
            self.observer.plan(
                k,
                t,
                PlanStep(
                    view=view,
                    pixel_paths=cands.proposal.pixel_paths,
                    labels=cands.proposal.labels,
                    keep=cands.keep,
                    candidates=[np.vstack([here, w]) for w in cands.world],
                    scores=np.asarray(rr.scores, dtype=np.float64),
                    chosen=pick,
                    heights=step.heights,
                    origin=np.asarray(cands.origin, dtype=np.float64),
                ),
            )
        return cands.world[pick]


def run_batch(
    scenario: Scenario,
    robot: str,
    proposer: Proposer,
    affordance: Affordance,
    cfg: RunConfig,
    *,
    episodes: Sequence[Scenario] | None = None,
) -> list[RunResult]:
    """``cfg.runs`` runs per mode of ``robot`` in ``scenario`` (module docstring), in one batch.
    Returns results ordered mode by mode, run by run. ``episodes`` (``cfg.runs`` of them, on
    ``scenario.terrain``) gives run ``i`` a scenario of its own, in both modes: its start, goals,
    routes and regions (``bench --worlds``: worlds tiled on one terrain)."""
    spec = get_robot(robot)
    jobs = [(mode, i) for mode in cfg.modes for i in range(cfg.runs)]
    n = len(jobs)
    results = [RunResult(run=i, mode=m) for m, i in jobs]
    runs = list(episodes) if episodes is not None else [scenario] * cfg.runs
    if len(runs) != cfg.runs:
        raise ValueError(f"episodes: give one per run ({cfg.runs}), got {len(runs)}")
    starts = np.stack([run_start(runs[i], cfg.seed, i) for _, i in jobs])
    obs = _OBSERVER.get()
    choose = Chooser(proposer, affordance, cfg, results, obs)
    # Progress in simulated seconds over the batch: each run counts up to its time-out, a run
    # that ends counts the rest of it at once; so the bar moves (with a time left) while all the
    # runs are still going, as they do together to the end for a slow robot.
    budget = math.ceil(n * cfg.timeout_s)
    bar = progress(budget, desc=f"bench {scenario.name}/{robot} ({n} runs)", unit="sim-s")
    per_job = [runs[i] for _, i in jobs]
    with (
        bar,
        EpisodeBatch(
            scenario, spec, cfg, n, num_threads=cfg.num_threads, episodes=per_job
        ) as batch,
    ):
        batch.reset(starts, results)
        if obs is not None:
            batch.on_pose = obs.pose
            obs.start(scenario, robot, jobs)
        steps = 0
        while batch.running.any():
            batch.step(choose)
            steps += 1
            if steps % 10 == 0:
                t = np.minimum(batch.t, cfg.timeout_s)
                done_s = np.where(batch.running, t, cfg.timeout_s).sum()
                bar.update(max(0, min(budget, int(done_s)) - bar.n))
        bar.update(budget - bar.n)
    if obs is not None:
        obs.end(results)
    return results
