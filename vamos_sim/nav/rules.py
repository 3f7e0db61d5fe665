"""The closed loop's termination rules, once for both faces (``episode.EpisodeBatch``): its
config (:class:`EpisodeConfig`, with the minimum score a candidate needs to be executed) and
the failure tests of a whole batch (:func:`terminations`), written with
``vamos_sim.data.labels``' predicates (``fell``, ``stalled``, ``off_map``) and the loop's own
``LabelConfig`` (:attr:`EpisodeConfig.labels`), no threshold copied.

- **fall**: roll or pitch past ``fall_tilt_deg`` (45 deg); no vertical-speed test.
- **off map**: the base within ``off_map_margin_m`` (0.3 m) of the terrain's edge (a fall).
- **stuck**: the base's mean speed over the last ``stuck_window_s`` (8 s) below
  ``stuck_m / stuck_window_s`` (it moved less than ``stuck_m``, 0.3 m, in the window), while
  tracking or holding; rotating in place clears the history. Tested once the history spans the
  window: it holds the position from ``ceil(stuck_window_s / control_dt)`` control steps back
  (:class:`StallHistory`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vamos_sim.data.labels import (
    Bounds,
    LabelConfig,
    fell,
    off_map,
    roll_pitch,
    stalled,
)
from vamos_sim.errors import check_field

NO_SPEED_TEST_VZ = -float(np.finfo(np.float64).max)
"""The loop's ``LabelConfig.fall_vz``: the most negative finite speed, m/s, which no vertical
speed is below, so the loop's fall rule is the tilt alone (no speed test). Not ``-inf``:
``LabelConfig`` takes finite values, and its validation is part of the data sets' code
identity (``rows_code_hash``), which a change there would orphan."""


@dataclass(frozen=True, kw_only=True)
class EpisodeConfig:
    """The rules of a closed-loop episode (``RunConfig`` adds the batch's runs and sensing)."""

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
    off_map_margin_m: float = 0.3
    """A base closer than this to the terrain's edge has left the map (a fall), metres: the
    loop's margin, tighter than the labels' 0.6 m (a run's robot may drive near the edge)."""
    replan_s: float = 20.0
    """Re-plan after this long on one plan, seconds."""
    min_score: float = 0.0
    """The least score (``planner.rerank``'s, in [0, 1]: the covered minimum times the reach)
    a candidate needs to be executed, with modulation; when none reaches it the loop samples
    again (``resample_rounds``), turns to look (the state machine's looks) and only then counts
    a plan failure, so it never drives a path scored below it (``episode``'s module
    docstring). 0: off (every candidate is usable, as before the minimum), the default, from
    the sweep in BENCHMARKS.md (``scripts/sweep_min_score.py``): any minimum stalls both robots
    in the narrow corridor, whose every candidate the shipped models score about 0, though 0.05
    lifts Hound's long course from 4/10 to 10/10. Without modulation (the planner's first
    candidate, the paper's baseline) it does not apply."""
    resample_rounds: int = 2
    """Times a planning step below ``min_score`` samples again (``candidates.plan_step``: more
    candidates at a higher temperature) before it turns to look."""

    def __post_init__(self) -> None:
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
        check_field(
            math.isfinite(self.min_score) and 0.0 <= self.min_score <= 1.0,
            "min_score",
            "a score in [0, 1]",
            self.min_score,
        )
        check_field(
            int(self.resample_rounds) == self.resample_rounds and self.resample_rounds >= 0,
            "resample_rounds",
            "an integer >= 0",
            self.resample_rounds,
        )
        check_field(
            0 < self.fall_tilt_deg <= 180,
            "fall_tilt_deg",
            "in (0, 180] degrees",
            self.fall_tilt_deg,
        )
        check_field(
            math.isfinite(self.off_map_margin_m) and self.off_map_margin_m >= 0,
            "off_map_margin_m",
            "a number >= 0 (metres)",
            self.off_map_margin_m,
        )

    @property
    def labels(self) -> LabelConfig:
        """The loop's termination rules as ``data.labels`` predicates read them: the fall rule
        is the tilt only (``fall_vz = NO_SPEED_TEST_VZ``); ``off_map`` with this margin; the
        stall rule is ``stalled`` on the base's mean speed over the window (the distance moved
        over its duration) against ``stuck_m / stuck_window_s``, tested once the history spans
        the window (``wall_grace_s``, the history's span in whole control steps:
        :class:`StallHistory`)."""
        return LabelConfig(
            fall_tilt_deg=self.fall_tilt_deg,
            fall_vz=NO_SPEED_TEST_VZ,
            off_map_margin_m=self.off_map_margin_m,
            wall_tau=self.stuck_m / self.stuck_window_s,
            wall_grace_s=self.stuck_window_s,
            wall_window_s=self.stuck_window_s,
        )


class StallHistory:
    """Per episode, a ring of the base's last ``steps + 1`` positions, one per control step on
    the clock (``xy``: (n, steps + 1, 2) metres, world frame; ``count``: (n,) positions pushed
    since the last clear). ``steps = ceil(window_s / control_dt)``: the history spans the
    window once it holds the position from ``steps`` control steps back, the one test of
    "spans the window" (``stalled``'s grace, within its 1e-9 s)."""

    def __init__(self, n: int, window_s: float, control_dt: float) -> None:
        self.steps = max(1, math.ceil(window_s / control_dt - 1e-9))
        self.control_dt = float(control_dt)
        self.xy = np.zeros((n, self.steps + 1, 2))
        self.count = np.zeros(n, dtype=np.int64)

    def push(self, rows: NDArray[np.int64], xy: NDArray[np.float64]) -> None:
        """Append (len(rows), 2) positions to ``rows``' rings."""
        self.xy[rows, self.count[rows] % (self.steps + 1)] = xy
        self.count[rows] += 1

    def clear(self, rows: NDArray[np.int64]) -> None:
        """Forget ``rows``' positions (a rotation in place, a put-back)."""
        self.count[rows] = 0

    def mean_speed(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """((n,) the base's mean planar speed over the history, m/s: the distance from its
        oldest to its newest position over the time between them, NaN with fewer than 2;
        (n,) that time, seconds, at most ``steps * control_dt``)."""
        held = np.minimum(self.count, self.steps + 1)
        rows = np.arange(len(held))
        newest = self.xy[rows, (self.count - 1) % (self.steps + 1)]
        oldest = self.xy[rows, (self.count - held) % (self.steps + 1)]
        span = np.maximum(held - 1, 0) * self.control_dt
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = np.where(span > 0, np.hypot(*(newest - oldest).T) / span, np.nan)
        return speed, span


def terminations(
    *,
    xy: NDArray[np.float64],
    vz: NDArray[np.float64],
    quat: NDArray[np.float64],
    history: StallHistory,
    labels: LabelConfig,
    bounds: Bounds,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """The loop's failure tests for the whole batch: (fell, off_map, stuck), each (n,) bool.

    xy: (n, 2) base positions, metres, world frame; vz: (n,) vertical base speed, m/s; quat:
    (n, 4) base orientation (w, x, y, z); history: the stall rings, the newest entry ``xy``
    (pushed before); labels: :attr:`EpisodeConfig.labels`; bounds: ``map_bounds``."""
    roll, pitch = roll_pitch(quat)
    speed, span = history.mean_speed()
    return fell(vz, roll, pitch, labels), off_map(xy, bounds), stalled(speed, span, labels)
