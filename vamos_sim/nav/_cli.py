"""``vamos-sim scenario export``: a built-in scenario as a scenario file (``nav.scenario_file``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro

from vamos_sim.errors import check_field


@dataclass(frozen=True, kw_only=True)
class ScenarioExportConfig:
    """Write a built-in scenario as FILE.json and its heights as FILE.npy beside it."""

    name: Annotated[str, tyro.conf.Positional, tyro.conf.arg(metavar="NAME")]
    """A built-in scenario (``cross-embodiment``, ``obstacle-filter``, ``course-corridor`` ...)."""
    out: Path
    """The scenario file to write, ending in .json (the heights go to the .npy of its stem)."""
    seed: int = 0
    """Seed the scenario is built from (>= 0)."""
    force: bool = False
    """Replace a scenario file already at --out (never a file of another kind)."""

    def __post_init__(self) -> None:
        ok = not isinstance(self.seed, bool) and int(self.seed) == self.seed and self.seed >= 0
        check_field(ok, "seed", "an integer >= 0", self.seed)


def run_export(cfg: ScenarioExportConfig) -> int:
    """Build the scenario, write it, print what was written."""
    from vamos_sim.nav.scenario_file import write_scenario
    from vamos_sim.nav.scenarios import get_scenario

    sc = get_scenario(cfg.name, cfg.seed)
    out, npy = write_scenario(sc, cfg.out, force=cfg.force)
    print(f"wrote {out} (heights {npy.name}): {sc.name}, seed {sc.seed}")
    return 0
