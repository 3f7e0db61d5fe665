"""``vamos-sim affordance-map``: the command-line face of ``vamos_sim.affordance.maps`` (it
prints; the library returns). ``train-affordance`` is ``vamos_sim/viz/_cli_train.py``'s (it
draws the training curve too)."""

from __future__ import annotations

from vamos_sim.affordance.maps import AffordanceMapConfig, write_affordance_map

__all__ = ["AffordanceMapConfig", "run_affordance_map"]


def run_affordance_map(cfg: AffordanceMapConfig) -> int:
    """Write the maps' figure and ``.npz``, and say where."""
    npz = write_affordance_map(cfg)
    print(f"wrote {cfg.out} and {npz}")
    return 0
