"""Affordance models: F(M, x, y, a) -> [0, 1], per robot.

Public API::

    load(name_or_path, robot=None) -> AffordanceModel    "spot" / "hound": the shipped models
    weights_sha256(name_or_path) -> str | None            what identifies the model load reads
    AffordanceModel.score(heights, cell_size, points, headings) -> (N,)  in [0, 1]
    AffordanceModel.dense(heights, cell_size, headings=None) -> (H, rows, cols)
    CropConfig                                            the crop the model sees
    HEADING_BINS                                          the 8 training headings, radians

Beside the model, not inside it: training (``vamos_sim.affordance.train``), metrics
(``.metrics``), export to ONNX and to the deployment stack's value-map graph (``.export``),
dense maps and the paper's figure (``.maps``).
"""

from vamos_sim.affordance._crop import CropConfig
from vamos_sim.affordance._dense import HEADING_BINS
from vamos_sim.affordance._model import (
    FORMAT,
    FORMAT_VERSION,
    AffordanceModel,
    load,
    weights_sha256,
)

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "HEADING_BINS",
    "AffordanceModel",
    "CropConfig",
    "load",
    "weights_sha256",
]
