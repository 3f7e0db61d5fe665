"""vamos-sim: embodiment-specific affordance models for robot navigation, built in simulation.

Layers, bottom to top (each imports only the layers below it):
``terrain``, ``robots`` -> ``sim`` -> ``data`` -> ``locomotion`` -> ``affordance`` ->
``planner`` -> ``nav`` -> ``viz`` -> ``cli``.
"""

__version__ = "0.1.0"
