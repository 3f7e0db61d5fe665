"""The ``vamos-sim`` command line: a thin dispatcher.

Each command is one config dataclass (parsed by tyro, one docstring per field) and one
``run(cfg)``. Commands are imported lazily so that ``vamos-sim --help`` is fast and a command
whose optional extra is missing fails alone, with the install hint, instead of breaking the rest.

Errors: every command runs inside ``vamos_sim._cli_errors.guarded``, so a command only raises
(``vamos_sim.errors.UserError`` or a ``ValueError`` naming the value and the fix): the user sees
``vamos-sim CMD: error: MESSAGE`` on one line and exit status 2; tyro's parse errors are the same
one line; ``VAMOS_SIM_DEBUG=1`` shows tracebacks. A new command needs nothing but its entry below.

``--quiet``, given to any command, is taken here: no progress bar or progress lines and no log
lines below WARNING (``vamos_sim.logs.setup_cli_logging``); what the command prints stays.
"""

from __future__ import annotations

import functools
import importlib
import itertools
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
        "vamos_sim.viz._cli",
        "TerrainShowArgs",
        "run_terrain_show",
        "preview one terrain of a set: DIR --index I --out x.png [--rerun] [--rerun-save F.rrd]",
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
    "robots list": (
        "vamos_sim.robots._cli",
        "RobotsListConfig",
        "run_list",
        "every registered robot (built-in or from a plugin) and where it came from [--json]",
    ),
    "collect": (
        "vamos_sim.viz._cli_collect",
        "CollectVizConfig",
        "run_collect",
        "a robot's labelled data set over a terrain set: --robot R --terrains DIR --out DIR",
    ),
    "data stats": (
        "vamos_sim.data._cli",
        "StatsConfig",
        "run_stats",
        "success per kind and heading, causes, class balance of a data set: DIR [--json]",
    ),
    "train-policy": (
        "vamos_sim.locomotion._cli",
        "TrainPolicyConfig",
        "run_train",
        "train the Spot-proxy locomotion policy (PPO, rsl-rl): --out runs/NAME [--resume]",
    ),
    "eval-policy": (
        "vamos_sim.locomotion._cli",
        "EvalPolicyConfig",
        "run_eval",
        "success and velocity tracking of a Spot policy per terrain: --episodes N [--json]",
    ),
    "train-affordance": (
        "vamos_sim.viz._cli_train",
        "TrainAffordanceConfig",
        "run_train_affordance",
        "train a robot's affordance model from a data set (and its training curve PNG): "
        "--robot R --data DIR --out DIR",
    ),
    "affordance-map": (
        "vamos_sim.affordance._cli",
        "AffordanceMapConfig",
        "run_affordance_map",
        "dense affordance maps of a scene, models side by side: --out map.png [--robot ...]",
    ),
    "affordance-probe": (
        "vamos_sim.viz._cli_probe",
        "AffordanceProbeConfig",
        "run_affordance_probe",
        "an affordance model against its robot's rollouts on primitive scenes (steps, ledges, "
        "walls, ditches, slopes, stairs): --robot R [--affordance DIR] [--json] [--out DIR]",
    ),
    "bench": (
        "vamos_sim.viz._cli_bench",
        "BenchVizConfig",
        "run_bench",
        "closed-loop runs with and without modulation: --scenario S|F.json --robot R --runs N",
    ),
    "scenario export": (
        "vamos_sim.nav._cli",
        "ScenarioExportConfig",
        "run_export",
        "a built-in scenario as a file for bench --scenario: NAME --seed S --out FILE.json",
    ),
    "figures dataset": (
        "vamos_sim.viz._cli",
        "DatasetFigureArgs",
        "run_dataset_figure",
        "a data set's success by kind and heading as a heat map PNG beside it: DIR",
    ),
    "figures bench": (
        "vamos_sim.viz._cli",
        "BenchFigureArgs",
        "run_bench_figure",
        "a bench --all report's success table and path-choice bars as PNGs beside it: DIR",
    ),
    "figures training": (
        "vamos_sim.viz._cli",
        "TrainingFigureArgs",
        "run_training_figure",
        "training curve PNG beside each affordance model or train-policy run: DIR [DIR ...]",
    ),
    "figures affordance": (
        "vamos_sim.viz._cli",
        "AffordanceFigureArgs",
        "run_affordance_figure",
        "robots' affordance maps side by side (missing models say so): --out x.png [--model ...]",
    ),
}


#: Taken by the dispatcher from any command's options: no progress, warnings and errors only.
QUIET = "--quiet"


def _usage(prefix: Sequence[str] = ()) -> str:
    """The command list (those starting with the words ``prefix``, if given)."""
    names = _names(prefix)
    width = max((len(k) for k in names), default=10)
    group = " ".join(prefix) or "COMMAND"
    lines = [f"usage: vamos-sim {group} [options]   (vamos-sim COMMAND --help for options)", ""]
    lines += [f"  {name:<{width}}  {COMMANDS[name][3]}" for name in names]
    lines += ["", f"Every command also takes {QUIET}: no progress bar or log lines, warnings only."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vamos-sim`` console script."""
    from vamos_sim._cli_errors import guarded
    from vamos_sim.logs import setup_cli_logging

    args = list(sys.argv[1:] if argv is None else argv)
    quiet = QUIET in args
    args = [a for a in args if a != QUIET]
    setup_cli_logging(quiet=quiet)
    # Longest match first, so "terrains generate" wins over a hypothetical "terrains".
    for name in sorted(COMMANDS, key=lambda k: -len(k.split())):
        if args[: len(name.split())] == name.split():
            options = args[len(name.split()) :]
            return guarded(
                f"vamos-sim {name}", functools.partial(_run, name, options), args=options
            )
    # "vamos-sim terrains" alone (or with --help) lists the terrains commands, as "vamos-sim" does.
    words = list(itertools.takewhile(lambda a: not a.startswith("-"), args))
    group = next((words[:n] for n in range(len(words), 0, -1) if _in_group(words[:n])), [])
    if words != group or (len(args) > len(words) and args[len(words)] not in ("-h", "--help")):
        bad = " ".join(words) if words != group else args[len(words)]
        print(
            f"vamos-sim: error: unknown {'command' if words != group else 'option'} {bad!r}; "
            f"commands: {', '.join(_names(group))} (`vamos-sim COMMAND --help` for its options)",
            file=sys.stderr,
        )
        return 2
    print(_usage(group))
    return 0


def _run(name: str, args: list[str]) -> object:
    """Import command ``name``, parse ``args`` into its config and run it."""
    from vamos_sim._cli_errors import parse
    from vamos_sim._cli_help import install

    install()  # --help shows the docstrings without their reST backticks
    module_name, cfg_name, run_name, help_ = COMMANDS[name]
    module = importlib.import_module(module_name)
    description = f"{help_} ({QUIET}: no progress bar or log lines, warnings only)"
    cfg = parse(getattr(module, cfg_name), args, prog=f"vamos-sim {name}", description=description)
    return getattr(module, run_name)(cfg)


def _names(prefix: Sequence[str]) -> list[str]:
    """The commands starting with the words ``prefix``."""
    return [k for k in COMMANDS if k.split()[: len(prefix)] == list(prefix)]


def _in_group(words: Sequence[str]) -> bool:
    """Whether some command starts with ``words`` (and is longer)."""
    return any(k.split()[: len(words)] == list(words) for k in COMMANDS)


if __name__ == "__main__":
    raise SystemExit(main())
