"""Seeing what vamos-sim does: rerun recordings and the paper's figures.

The top library layer (above data, affordance, nav and planner; below the CLI): nothing below
imports it. Public API::

    open_recording(name, spawn=, save=)   a rerun recording: spawned viewer and/or .rrd file
    viewer_unavailable()                  why no viewer can be spawned here (None: one can)
    record_terrain(rec, terrain)          one terrain (+ an affordance model's layers)
    record_dataset(rec, DIR, terrains)    a data set's rollouts, rolled out again from its rows
    BenchRecorder(rec)                    closed-loop runs (with nav.runner.observe)
    dataset_figure, success_table_figure, path_choice_figure, training_figure,
    affordance_figure, probe_figure       PNG figures beside the data (vamos_sim.viz.figures)

The rerun SDK is imported only when a recording is opened.
"""

from vamos_sim.viz._session import Recording, open_recording, viewer_unavailable
from vamos_sim.viz.bench_rec import BenchRecorder
from vamos_sim.viz.collect_rec import record_dataset
from vamos_sim.viz.figures import (
    affordance_figure,
    dataset_figure,
    path_choice_figure,
    probe_figure,
    success_table_figure,
    training_figure,
)
from vamos_sim.viz.terrain_rec import record_terrain

__all__ = [
    "BenchRecorder",
    "Recording",
    "affordance_figure",
    "dataset_figure",
    "open_recording",
    "path_choice_figure",
    "probe_figure",
    "record_dataset",
    "record_terrain",
    "success_table_figure",
    "training_figure",
    "viewer_unavailable",
]
