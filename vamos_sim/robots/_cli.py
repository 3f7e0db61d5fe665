"""``vamos-sim robots list``: every registered robot and where it came from."""

from __future__ import annotations

import json
from dataclasses import dataclass

from vamos_sim.robots._plugins import GROUP
from vamos_sim.robots._registry import get_robot, refused_robots, robot_sources, robots


@dataclass(frozen=True, kw_only=True)
class RobotsListConfig:
    """``vamos-sim robots list [--json]``."""

    json: bool = False
    """Print one JSON object instead of the table: ``{"robots": [{"name", "source",
    "description", "command_speed", "affordance_model"}], "refused": {name: reason}}``."""


def rows() -> list[dict[str, object]]:
    """One record per registered robot (the ``--json`` document's ``robots``)."""
    sources = robot_sources()
    out: list[dict[str, object]] = []
    refused = refused_robots()
    for name in robots():
        if name in refused:  # a plugin claims a built-in's name: listed with the refusals
            continue
        spec = get_robot(name)
        shipped = spec.affordance_model
        out.append(
            {
                "name": name,
                "source": sources[name],
                "description": spec.description,
                "command_speed": spec.command_speed,
                "affordance_model": str(shipped) if shipped and shipped.is_dir() else None,
            }
        )
    return out


def run_list(cfg: RobotsListConfig) -> int:
    """Print the registered robots (name, source, what it is) and any refused plugin."""
    table, refused = rows(), refused_robots()
    if cfg.json:
        print(json.dumps({"robots": table, "refused": refused}, sort_keys=True))
        return 0
    w_name = max(len(str(r["name"])) for r in table)
    w_src = max(len(str(r["source"])) for r in table)
    for r in table:
        model = "shipped affordance model" if r["affordance_model"] else "no shipped model"
        print(f"{r['name']:<{w_name}}  {r['source']:<{w_src}}  {r['description']} ({model})")
    for name, reason in refused.items():
        print(f"{name:<{w_name}}  REFUSED: {reason}")
    print(f"(plugins register robots under the entry-point group {GROUP!r})")
    return 0
