"""``vamos-sim train-affordance`` with its figure: the model directory also gets
``training_curve.png`` (``figures.training_figure``: loss per epoch, validation ROC-AUC per kind),
drawn from the ``metrics.json`` just written, as ``bench --all`` draws its report's figures.

The curve is one of the files the command writes (``affordance.model_dir.OWNED``), so ``--force``
replaces it with the model: no curve of a replaced model is left beside the new one.
"""

from __future__ import annotations

from vamos_sim.affordance.model_dir import TrainAffordanceConfig, summary, train_affordance

__all__ = ["TrainAffordanceConfig", "run_train_affordance"]


def run_train_affordance(cfg: TrainAffordanceConfig) -> int:
    """Train (or find the same model finished), then draw its training curve beside it."""
    result = train_affordance(cfg)
    print(summary(cfg.out, cfg.robot, cfg.train, result))
    from vamos_sim.viz.figures import training_figure

    print(f"figure: {training_figure(cfg.out)}")
    return 0
