"""The paper's closed-loop state machine, for one robot, pure logic (no physics).

Receding horizon: plan, track the first ``m`` of the 5 predicted waypoints, re-plan on reaching
them or after ``replan_s`` (20 s); while the goal is outside the camera's image, rotate in place
toward it until it is in view; within ``approach_m`` of the final goal, drive straight to it.
Course waypoints (about every 10 m on long courses) are sought one after the other; the run ends
at the goal (``done``), or by the caller's time-out.

Each control step the episode (``episode.py``) calls :meth:`StateMachine.update` with what the
robot senses and gets an :class:`Action`: ``"plan"`` (the episode waits for its caller's
decision, then calls :meth:`StateMachine.set_plan`, :meth:`StateMachine.look` if no candidate
reached the minimum score, or :meth:`StateMachine.plan_failed` if no candidate survived),
``"rotate"`` (turn in place, sign of ``turn``: toward an unseen goal, or a look), ``"track"``
(follow ``waypoints``), ``"hold"`` (stand still: after a planning step that gave nothing, before
the next) or ``"done"``.

**Looks.** When no candidate reaches the minimum score (``EpisodeConfig.min_score``) the loop
turns to look before it counts a failure: the first look turns to ``look_deg`` past the goal's
bearing on the goal's side, the second as far on the other side, each then planning again; once
the ``looks`` of a stretch (since the last plan or put-back) are spent, :meth:`look` says so and
the caller counts a plan failure. A look ends at its heading, after ``look_s``, or once the base
has moved ``look_travel_m`` from where the looking began, whichever comes first: a robot that
cannot turn in place (Hound, a car: its tightest turn carries it 0.43 m forward per 30 deg)
looks only that far, since a look is a motion no candidate's score covers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

Mode = Literal["plan", "rotate", "track", "hold", "done"]
_LOOK_TOL = math.radians(3.0)
"""A look has reached its heading within this, radians."""


@dataclass(frozen=True, kw_only=True)
class StateMachineConfig:
    """Timing and tolerances of the loop."""

    track_m: int = 3
    """Waypoints of each plan tracked before re-planning (3 short courses, 4 long)."""
    replan_s: float = 20.0
    """Re-plan after this long on one plan, seconds (the paper's 20 s)."""
    reach_m: float = 0.5
    """A tracked waypoint is reached within this distance of the base, metres."""
    waypoint_m: float = 1.5
    """A course waypoint (not the goal) is passed within this distance, metres."""
    goal_m: float = 0.8
    """The goal is reached within this distance, metres."""
    approach_m: float = 1.5
    """Within this distance of the final goal the robot drives straight to it without planning,
    metres (the planner's paths to a goal this near are too short for the camera to see: the
    ground under the image's bottom edge is 0.4-0.7 m ahead)."""
    retry_s: float = 1.0
    """After a planning step that gave no usable candidate, hold still this long before
    planning again, seconds."""
    looks: int = 2
    """Looks (module docstring) per stretch before a planning step below the minimum score is
    a plan failure."""
    look_deg: float = 30.0
    """A look's heading past the goal's bearing, degrees (the goal stays in the 80 deg image)."""
    look_s: float = 3.0
    """Longest look, seconds."""
    look_travel_m: float = 0.05
    """Looks end once the base has moved this far from where the looking began, metres."""

    def __post_init__(self) -> None:
        if int(self.track_m) != self.track_m or not 1 <= self.track_m <= 5:
            raise ValueError(f"track_m must be an integer in [1, 5], got {self.track_m!r}.")
        if int(self.looks) != self.looks or self.looks < 0:
            raise ValueError(f"looks must be an integer >= 0, got {self.looks!r}.")
        for name in (
            "replan_s",
            "reach_m",
            "waypoint_m",
            "goal_m",
            "approach_m",
            "retry_s",
            "look_deg",
            "look_s",
            "look_travel_m",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}.")


@dataclass(frozen=True)
class Action:
    """What the robot does this control step."""

    mode: Mode
    """``plan``, ``rotate``, ``track``, ``hold`` or ``done``."""
    turn: float = 0.0
    """Rotate: the bearing of the goal from the heading, radians (its sign is the direction)."""
    waypoints: NDArray[np.float64] | None = None
    """Track: (W, 2) metres, world frame, the waypoints still ahead."""


@dataclass
class StateMachine:
    """One robot's loop state (module docstring)."""

    goals: tuple[tuple[float, float], ...]
    """Course waypoints, then the goal, (x, y) metres, world frame."""
    config: StateMachineConfig = field(default_factory=StateMachineConfig)
    """Timing and tolerances."""

    def __post_init__(self) -> None:
        if not self.goals:
            raise ValueError("goals must hold at least the goal (x, y).")
        self.goal_index = 0
        self.plan: NDArray[np.float64] | None = None  # (m, 2) tracked waypoints
        self.plan_index = 0
        self.plan_time = -math.inf
        self.retry_until = -math.inf
        self.plans = 0
        self.reached: list[tuple[float, float]] = []  # base (x, y) at each waypoint reached
        self.looks = 0  # looks taken this stretch
        self._look: tuple[float, float] | None = None  # (target yaw rad, started at s)
        self._look_from = np.zeros(2)  # where this stretch's looking began, metres
        self._look_side = 1.0

    @property
    def goal(self) -> tuple[float, float]:
        """The goal being sought now (a course waypoint or the final goal)."""
        return self.goals[self.goal_index]

    def bearing(self, xy: NDArray[np.float64], yaw: float) -> float:
        """Bearing of the current goal from the heading, radians in [-pi, pi)."""
        g = self.goal
        b = math.atan2(g[1] - xy[1], g[0] - xy[0]) - yaw
        return (b + math.pi) % (2 * math.pi) - math.pi

    def update(
        self,
        t: float,
        xy: NDArray[np.float64],
        yaw: float,
        goal_in_view: bool | Callable[[], bool],
    ) -> Action:
        """t: seconds since the run started; xy: (2,) base position, metres, world frame; yaw:
        radians; goal_in_view: whether the current goal projects inside the camera image (a
        callable is asked only when the answer matters: before planning)."""
        cfg = self.config
        last = self.goal_index == len(self.goals) - 1
        d = math.hypot(self.goal[0] - xy[0], self.goal[1] - xy[1])
        if last and d <= cfg.goal_m:
            return Action("done")
        if last and d <= cfg.approach_m:
            return Action("track", waypoints=np.array([self.goal], dtype=np.float64))
        if not last and d <= cfg.waypoint_m:
            self.goal_index += 1
            self.plan = None  # a new goal: plan for it
            return self.update(t, xy, yaw, goal_in_view=goal_in_view)
        if self.plan is not None:
            while (
                self.plan_index < len(self.plan)
                and math.hypot(*(self.plan[self.plan_index] - xy)) <= cfg.reach_m
            ):
                # Where the base stood, not the waypoint: a waypoint cut short at a wall's face
                # is "reached" from 0.5 m before it, and a put-back there lands in the wall.
                self.reached.append((float(xy[0]), float(xy[1])))
                self.plan_index += 1
            if self.plan_index < len(self.plan) and t - self.plan_time < cfg.replan_s:
                return Action("track", waypoints=self.plan[self.plan_index :])
            self.plan = None
        if self._look is not None:
            yaw_to, started = self._look
            err = (yaw_to - yaw + math.pi) % (2 * math.pi) - math.pi
            moved = math.hypot(*(xy - self._look_from))
            if abs(err) > _LOOK_TOL and t - started < cfg.look_s and moved < cfg.look_travel_m:
                return Action("rotate", turn=err)
            self._look = None  # looked: plan again
        if t < self.retry_until:
            return Action("hold")
        if not (goal_in_view() if callable(goal_in_view) else goal_in_view):
            return Action("rotate", turn=self.bearing(xy, yaw))
        return Action("plan")

    def set_plan(self, t: float, waypoints: NDArray[np.float64]) -> None:
        """The chosen candidate's world points ((k, 2) metres): track its first ``track_m``."""
        wp = np.asarray(waypoints, dtype=np.float64)[:, :2]
        if wp.ndim != 2 or len(wp) == 0 or not np.all(np.isfinite(wp)):
            raise ValueError(f"waypoints must be finite (k >= 1, 2) metres, got shape {wp.shape}.")
        self.plan = wp[: self.config.track_m].copy()
        self.plan_index = 0
        self.plan_time = t
        self.plans += 1
        self.looks, self._look = 0, None

    def plan_failed(self, t: float) -> None:
        """No usable candidate: hold still for ``retry_s``, then plan again."""
        self.plan = None
        self._look = None
        self.retry_until = t + self.config.retry_s

    def look(self, t: float, xy: NDArray[np.float64], yaw: float) -> bool:
        """No candidate reached the minimum score: turn to look (the stretch's next look, module
        docstring) and plan again when it ends, True; the stretch's looks are spent, False (the
        caller counts a plan failure). xy: (2,) metres, world frame; yaw: radians."""
        cfg = self.config
        if self.looks >= cfg.looks:
            return False
        if self.looks == 0:
            self._look_from = np.asarray(xy, dtype=np.float64)[:2].copy()
            self._look_side = 1.0 if self.bearing(xy, yaw) >= 0 else -1.0
        side = self._look_side if self.looks % 2 == 0 else -self._look_side
        g = self.goal
        to_goal = math.atan2(g[1] - xy[1], g[0] - xy[0])
        self._look = (to_goal + side * math.radians(cfg.look_deg), t)
        self.looks += 1
        self.plan = None
        return True

    def restart(self, t: float) -> None:
        """After an intervention (the robot was put back): forget the plan, plan afresh."""
        self.plan = None
        self.retry_until = -math.inf
        self.looks, self._look = 0, None
