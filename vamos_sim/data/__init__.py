"""Rollouts -> labels -> data set.

Public API::

    label_rollouts(robot, terrain, starts, headings, *, seed, ...) -> RolloutLabels
    label_rollouts_batch(robot, terrains, starts, headings, ...)    several terrains, one batch
    label_states(model, spec, qpos, commands, *, config, ...)       the robot-agnostic core
    load_dataset(DIR) -> Dataset                                    a collected data set
    CollectConfig, collect                                          ``vamos-sim collect``
    LabelConfig, Cause, CAUSES, compute_labels, termination_flags   the labels, in one place
"""

from vamos_sim.data.dataset import Dataset, load_dataset
from vamos_sim.data.labels import (
    CAUSES,
    LABEL_CAUSES,
    Cause,
    LabelConfig,
    Labels,
    compute_labels,
    make_stop_fn,
    roll_pitch,
    termination_flags,
)
from vamos_sim.data.rollouts import (
    RolloutLabels,
    label_rollouts,
    label_rollouts_batch,
    label_states,
)

__all__ = [
    "CAUSES",
    "LABEL_CAUSES",
    "Cause",
    "Dataset",
    "LabelConfig",
    "Labels",
    "RolloutLabels",
    "compute_labels",
    "label_rollouts",
    "label_rollouts_batch",
    "label_states",
    "load_dataset",
    "make_stop_fn",
    "roll_pitch",
    "termination_flags",
]
