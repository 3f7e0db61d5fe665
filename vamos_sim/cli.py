"""The ``vamos-sim`` command line: a thin dispatcher.

Each command is one config dataclass (parsed by tyro, one docstring per field) and one
``run(cfg)``. Commands are imported lazily so that ``vamos-sim --help`` is fast and a command
whose optional extra is missing fails alone, with the install hint, instead of breaking the rest.
"""

from __future__ import annotations

import importlib
import logging
import sys
from collections.abc import Sequence

# "command words" -> ("module", "ConfigClass", "run function", "one-line help")
COMMANDS: dict[str, tuple[str, str, str, str]] = {
    "demo": ("vamos_sim.demo", "DemoConfig", "run", "run the pipeline on a small default"),
    "terrains generate": (
        "vamos_sim.terrain._cli",
        "GenerateArgs",
        "run_generate",
        "generate (or finish) a terrain set: --out DIR [--preset NAME --count N --seed S]",
    ),
    "terrains show": (
        "vamos_sim.terrain._cli",
        "ShowArgs",
        "run_show",
        "PNG preview of one terrain of a set: DIR --index I --out x.png",
    ),
    "terrains sheet": (
        "vamos_sim.terrain._cli",
        "SheetArgs",
        "run_sheet",
        "contact sheet of several terrains of a set: DIR --out sheet.png [--indices ...]",
    ),
    "terrains export": (
        "vamos_sim.terrain._cli",
        "ExportArgs",
        "run_export",
        "mesh of one terrain of a set: DIR --index I --out x.obj|.ply|.stl",
    ),
    "vlm-data": (
        "vamos_sim.planner.vlm_data",
        "VlmDataConfig",
        "run",
        "hindsight path labels (image, prompt, target) for fine-tuning the planner: --out DIR",
    ),
}


def _usage() -> str:
    width = max((len(k) for k in COMMANDS), default=10)
    lines = ["usage: vamos-sim COMMAND [options]   (vamos-sim COMMAND --help for options)", ""]
    lines += [f"  {name:<{width}}  {help_}" for name, (_, _, _, help_) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vamos-sim`` console script."""
    import tyro

    args = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    # Longest match first, so "terrains generate" wins over a hypothetical "terrains".
    for name in sorted(COMMANDS, key=lambda k: -len(k.split())):
        words = name.split()
        if args[: len(words)] == words:
            module_name, cfg_name, run_name, help_ = COMMANDS[name]
            module = importlib.import_module(module_name)
            cfg_type = getattr(module, cfg_name)
            cfg = tyro.cli(
                cfg_type, args=args[len(words) :], prog=f"vamos-sim {name}", description=help_
            )
            result = getattr(module, run_name)(cfg)
            return int(result) if isinstance(result, int) else 0
    if args and args[0] not in ("-h", "--help"):
        print(f"vamos-sim: unknown command {' '.join(args[:2])!r}\n", file=sys.stderr)
        print(_usage(), file=sys.stderr)
        return 2
    print(_usage())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
