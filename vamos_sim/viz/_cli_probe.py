"""``vamos-sim affordance-probe``: the probe suite (``vamos_sim.affordance.probes``) with its
figure.

It prints the report (agreement overall, by family, by distance, the steps-up subset,
monotonicity, the disagreements), and with ``--json`` ends with one JSON line ``{"robot",
"probes", "agree", "agreement", "by_feature"}``. With ``--out DIR`` it writes ``DIR/report.json``
(every probe and figure), ``DIR/probes.png`` (score and truth against distance per feature,
``figures.probe_figure``), ``run.json`` and ``manifest.json`` (format ``vamos-sim affordance
probe``): ``--out`` is checked before any rollout, so a refused one costs nothing. ``--truth
DIR`` reuses the rollouts of an earlier ``--out DIR`` (same robot, controller identity and probes)
and only scores: a retrained model is probed in seconds.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vamos_sim.affordance.probes import ProbeSuite, format_report, load_probed, run_probes
from vamos_sim.affordance.probes import settings_of as probe_settings
from vamos_sim.errors import UserError
from vamos_sim.outputs import prepare_output, write_json, write_manifest, write_run

FORMAT = "vamos-sim affordance probe"
FORMAT_VERSION = 1
REPORT = "report.json"
#: What the command writes in ``--out`` (``--force`` removes these and nothing else).
OWNED = (REPORT, "probes.png", "run.json")


@dataclass(frozen=True, kw_only=True)
class AffordanceProbeConfig(ProbeSuite):
    """``vamos-sim affordance-probe``: an affordance model against its robot's rollouts on
    primitive scenes (steps, ledges, boxes, a wall, ditches, slopes, stair flights)."""

    robot: str
    """A registered robot's name: spot, hound or a plugin's (``vamos-sim robots list``); its
    controller's rollouts are the truth."""
    affordance: str | None = None
    """The model to probe: a model directory (``vamos-sim train-affordance --out``); default
    the robot's shipped model."""
    json: bool = False
    """End with one JSON line: robot, probes (scored), agree, agreement, by_feature."""
    out: Path | None = None
    """Directory for report.json, probes.png (the figure), run.json and manifest.json; default:
    print only."""
    force: bool = False
    """Replace a probe report in --out made with other settings (its own files only)."""
    truth: Path | None = None
    """An earlier affordance-probe --out of the same robot, controller and probes: reuse its
    rollouts and only score (a retrained model probed in seconds); default: roll out."""


def _changes(settings: dict[str, Any]) -> Any:
    def changes(found: dict[str, Any]) -> str | None:
        old = found.get("settings") or {}
        if old == settings:
            return None
        diff = [k for k in settings if old.get(k) != settings[k]]
        return ", ".join(f"{k} differs" for k in diff) or "other settings"

    return changes


def _read_truth(path: Path) -> dict[str, Any]:
    """``path/report.json`` of an earlier run (one-line errors for anything else)."""
    report = path / REPORT
    if not report.is_file():
        raise UserError(f"--truth {str(path)!r} holds no {REPORT}; give an affordance-probe --out")
    try:
        doc = json.loads(report.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise UserError(f"--truth: cannot read {str(report)!r} ({e})") from None
    if not isinstance(doc, dict):
        raise UserError(f"--truth: {str(report)!r} is not a probe report")
    return doc


def run_affordance_probe(cfg: AffordanceProbeConfig) -> int:
    """Check the model and ``--out``, run the suite, print (and write) the report."""
    t0 = time.perf_counter()
    load_probed(cfg.robot, cfg.affordance)  # a missing model or robot fails first, in one line
    truth = None if cfg.truth is None else _read_truth(cfg.truth)
    settings = probe_settings(cfg.robot, cfg, cfg.affordance)
    if cfg.out is not None:
        prepare_output(
            cfg.out, FORMAT, force=cfg.force, owned=list(OWNED), changes=_changes(settings)
        )
        write_manifest(cfg.out, FORMAT, FORMAT_VERSION, complete=False, settings=settings)
    report = run_probes(cfg.robot, cfg, affordance=cfg.affordance, truth=truth)
    print(format_report(report))
    if cfg.out is not None:
        from vamos_sim.viz.figures import PROBES_PNG, probe_figure

        doc = report.to_dict()
        write_json(cfg.out / REPORT, doc)
        png = probe_figure(doc, cfg.out / PROBES_PNG)
        write_run(
            cfg.out,
            "vamos-sim affordance-probe",
            out=str(cfg.out),
            affordance=cfg.affordance,
            truth=None if cfg.truth is None else str(cfg.truth),
            seconds=round(time.perf_counter() - t0, 2),
            timings=report.timings,
            load_average=list(os.getloadavg()),
            cpus=os.cpu_count(),
        )
        write_manifest(
            cfg.out, FORMAT, FORMAT_VERSION, complete=True, settings=settings,
            summary=report.json_line(),
        )  # fmt: skip
        print(f"wrote {cfg.out / REPORT} and {png}")
    if cfg.json:
        print(json.dumps(report.json_line()))
    return 0
