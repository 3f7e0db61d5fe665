"""The planner interface: location tokens, camera projection, candidate re-ranking, path metrics.

Public API::

    goal_prompt, encode_path, parse_paths, ParseResult   PaliGemma location tokens
    to_bin, from_bin, to_pixels, to_normalised           the binning convention
    PinholeCamera, CameraMount, CameraRig, RobotPose     camera model and frames
    pose_on_terrain, project, unproject_to_ground        world <-> pixels <-> heightfield
    Affordance, rerank, RerankResult, densify            affordance re-ranking of candidates
    vamos_sim.planner.metrics                            offline path metrics (mean/max L2,
                                                         last point, Frechet, DTW)

    PaliGemmaPlanner, PlanResult, TEMPERATURE_PRESETS    PaliGemma 2 adapter (``[vlm]`` extra),
                                                         from vamos_sim.planner.paligemma
    vamos_sim.planner._tiny_paligemma                    a tiny random PaliGemma 2 checkpoint
                                                         written locally (``write_tiny_paligemma``):
                                                         smoke tests of the adapter, no download
    vamos_sim.planner.labels                             hindsight path labels (curvature rank,
                                                         3 % drop, 50/50 horizons), JSONL
    vamos_sim.planner.trajectories                       trajectory sources of ``vlm-data``
    vamos_sim.planner.vlm_data                           ``vamos-sim vlm-data`` (resumable)

Nothing here imports ``transformers``: the PaliGemma adapter is imported on first use.
"""

from typing import Any

from vamos_sim.planner import metrics
from vamos_sim.planner.camera import (
    CameraMount,
    CameraRig,
    PinholeCamera,
    RobotPose,
    pose_on_terrain,
    project,
    rpy_matrix,
    unproject_to_ground,
)
from vamos_sim.planner.rerank import Affordance, RerankResult, densify, rerank
from vamos_sim.planner.tokens import (
    HALF_BIN,
    N_BINS,
    DropReason,
    ParseResult,
    encode_path,
    from_bin,
    goal_prompt,
    loc_token,
    parse_paths,
    to_bin,
    to_normalised,
    to_pixels,
)

__all__ = [
    "HALF_BIN",
    "N_BINS",
    "Affordance",
    "CameraMount",
    "CameraRig",
    "DropReason",
    "ParseResult",
    "PinholeCamera",
    "RerankResult",
    "RobotPose",
    "densify",
    "encode_path",
    "from_bin",
    "goal_prompt",
    "loc_token",
    "metrics",
    "parse_paths",
    "pose_on_terrain",
    "project",
    "rerank",
    "rpy_matrix",
    "to_bin",
    "to_normalised",
    "to_pixels",
    "unproject_to_ground",
]

_LAZY = {"PaliGemmaPlanner", "PlanResult", "TEMPERATURE_PRESETS"}


def __getattr__(name: str) -> Any:
    """The PaliGemma adapter's names, imported on first use (it loads transformers lazily too)."""
    if name in _LAZY:
        from vamos_sim.planner import paligemma

        return getattr(paligemma, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
