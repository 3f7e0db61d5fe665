"""``vamos-sim data stats``: the command-line face of ``vamos_sim.data.stats`` (it prints; the
library returns)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Annotated

import tyro

from vamos_sim._cli_types import PathOrURL
from vamos_sim.data.dataset import load_dataset
from vamos_sim.data.stats import dataset_stats, format_stats


@dataclass(frozen=True, kw_only=True)
class StatsConfig:
    """``vamos-sim data stats``: what a data set holds."""

    path: Annotated[PathOrURL, tyro.conf.Positional]
    """The data set directory or URL (``vamos-sim collect --out``)."""
    json: bool = False
    """Print one JSON object instead of tables."""


def run_stats(cfg: StatsConfig) -> int:
    """Print the statistics of the data set ``cfg.path``: tables, or one JSON object."""
    s = dataset_stats(load_dataset(cfg.path))
    print(json.dumps(s) if cfg.json else format_stats(s))
    return 0
