"""Rollouts -> labels -> data set.

Public API::

    label_rollouts(robot, terrain, starts, headings, *, seed, ...) -> RolloutLabels
    label_rollouts_batch(robot, terrains, starts, headings, ...)    several terrains, one batch
    label_states(scene, qpos, commands, *, config, ...)             the robot-agnostic core
    load_dataset(DIR) -> Dataset                                    a collected data set
    CollectConfig, collect                                          ``vamos-sim collect``
    LabelConfig, Cause, CAUSES, compute_labels, termination_flags   the labels, in one place
    fell, stalled, along_command, off_map, map_bounds              the termination rules
"""

from vamos_sim.data.dataset import Dataset, load_dataset
from vamos_sim.data.labels import (
    CAUSES,
    LABEL_CAUSES,
    Cause,
    LabelConfig,
    Labels,
    along_command,
    compute_labels,
    fell,
    make_stop_fn,
    map_bounds,
    off_map,
    roll_pitch,
    stalled,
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
    "along_command",
    "compute_labels",
    "fell",
    "label_rollouts",
    "label_rollouts_batch",
    "label_states",
    "load_dataset",
    "make_stop_fn",
    "map_bounds",
    "off_map",
    "roll_pitch",
    "stalled",
    "termination_flags",
]
