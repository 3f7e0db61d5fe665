"""The ``README.md`` that ``train-affordance`` writes into a model directory, from its manifest
and metrics alone (so a model trained again carries the same kind of README, its numbers its
own): the command, the data set and controller, the held-out metrics per terrain kind
(ROC-AUC among them) on the test and validation splits, the calibration and its ECE before and
after, the distillation's teachers, the files.

Notes by hand on a model go in ``NOTES.md`` beside it: no command writes or removes that file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from vamos_sim.affordance.train import TrainConfig

_COLUMNS = ("ROC-AUC", "balanced acc.", "accuracy", "Brier", "ECE")
_KEYS = ("roc_auc", "balanced_accuracy", "accuracy", "brier", "ece")


def _num(v: Any, digits: int = 3) -> str:
    """A metric as the table shows it: ``-`` where there is none (a kind of one class)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}f}"


def _changed_settings(train: Mapping[str, Any]) -> str:
    """The training settings that differ from ``TrainConfig``'s defaults, as ``name value``."""
    default = TrainConfig().to_dict()
    diff = [f"`{k}` {train[k]}" for k in sorted(train) if k in default and train[k] != default[k]]
    return ", ".join(diff) if diff else "none"


def _table(
    test: Mapping[str, Any], val: Mapping[str, Any] | None, other: Mapping[str, Any] | None
) -> list[str]:
    """The per-kind table: test metrics, the validation ROC-AUC, the comparison's ROC-AUC."""
    head = ["kind", "test rows", "success rate", *_COLUMNS, "val ROC-AUC"]
    if other is not None:
        head.append(f"{other['objective']} ROC-AUC")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    kinds = ["all", *sorted(test.get("per_kind", {}))]
    for kind in kinds:
        row = test["all"] if kind == "all" else test["per_kind"][kind]
        v = (val or {}).get("all") if kind == "all" else (val or {}).get("per_kind", {}).get(kind)
        cells = [kind, str(row["n"]), _num(row["positive_rate"], 2)]
        cells += [_num(row[k]) for k in _KEYS]
        cells[3] = f"**{cells[3]}**" if kind == "all" and cells[3] != "-" else cells[3]
        cells.append(_num((v or {}).get("roc_auc")))
        if other is not None:
            o = other["test"]["all"] if kind == "all" else other["test"]["per_kind"].get(kind, {})
            cells.append(_num((o or {}).get("roc_auc")))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _calibration(cal: Mapping[str, Any]) -> list[str]:
    lines = ["## Calibration", ""]
    if not cal.get("fitted_on"):
        return [*lines, f"None: {cal.get('note', 'not fitted')}.", ""]
    t, b, rate = cal["temperature"], cal["offset"], cal["train_success_rate"]
    why = (
        f"the log odds of the training rows' success rate {rate:.3f}: training draws "
        "class-balanced batches, so the network's logit is that of an even prior"
        if b
        else "none for this objective"
    )
    lines += [
        f"The score is `sigmoid(logit / T + offset) x gate` with **T = {t:.4f}** and offset "
        f"{b:.4f} ({why}), T fitted on the validation split by NLL "
        "(`vamos_sim/affordance/_calibration.py`). `score`, `dense` and both ONNX files apply "
        "both; `weights.npz` holds the weights as trained.",
        "",
        f"Expected calibration error ({cal['ece_bins']} equal-width bins):",
        "",
        "| split | uncalibrated | temperature alone "
        f"(T = {cal['temperature_only']:.3f}) | calibrated |",
        "|---|---|---|---|",
    ]
    for split, e in cal["ece"].items():
        lines.append(
            f"| {split} | {_num(e['uncalibrated'])} | {_num(e['temperature_only'])} | "
            f"**{_num(e['calibrated'])}** |"
        )
    return [*lines, ""]


def model_readme(manifest: Mapping[str, Any], metrics: Mapping[str, Any]) -> str:
    """README.md of a model directory (module doc). manifest: the model's manifest fields (as
    ``write_model`` writes them); metrics: ``TrainResult.metrics``."""
    robot = manifest["robot"]
    settings = manifest.get("settings", {})
    train = settings.get("train", {})
    data = manifest.get("data_manifest") or {}
    ctrl = (manifest.get("controller") or {}).get("controller") or {}
    counts = manifest.get("data_counts") or {}
    lines = [
        f"# {robot} affordance model",
        "",
        f'`vamos_sim.affordance.load("DIR")` ("{robot}" where this is the model its robot '
        "ships). Written by `vamos-sim train-affordance` from this directory's `manifest.json` "
        "and `metrics.json`; training again writes it again (notes by hand go in `NOTES.md`). "
        "Trained by",
        "",
        f"    {manifest.get('training_command', 'vamos-sim train-affordance ...')}",
        "",
        f"(training seed {train.get('seed', manifest.get('seed'))}; settings other than "
        f"`TrainConfig`'s defaults: {_changed_settings(train)}) on the data set "
        f"`{settings.get('data', '?')}`: {data.get('rows_done', '?')} rollouts, labels "
        + ", ".join(f"{k} {v}" for k, v in counts.items())
        + f"; data-set manifest sha256 `{str(manifest.get('data_manifest_sha256', ''))[:12]}...`"
        + (
            f"; controller `{ctrl['name']}`, identity `{str(ctrl.get('hash', ''))[:12]}...`"
            if "name" in ctrl
            else ""
        )
        + (f", policy `{ctrl['artifact_sha256'][:12]}...`" if ctrl.get("artifact_sha256") else "")
        + ".",
        "",
    ]
    test = metrics.get("test")
    comparison = manifest.get("comparison")
    if test is None:
        lines += ["No test terrains (too few to split): no held-out metrics.", ""]
    else:
        vf, tf = train.get("val_fraction"), train.get("test_fraction")
        lines += [
            "## Held-out metrics",
            "",
            f"Terrains held out per kind (test {tf}, validation {vf} of each kind's terrains; "
            "split by terrain, never by row: `metrics.json` lists them), the deployed, calibrated "
            "score, threshold 0.5"
            + (
                f"; the other objective, {comparison['objective']}, trained on the same split "
                "for comparison"
                if comparison
                else ""
            )
            + ". A kind whose test rows hold one class has no ROC-AUC (`-`).",
            "",
            *_table(test, metrics.get("val"), comparison),
            "",
        ]
    teachers = metrics.get("teachers")
    if teachers:
        for split in ("test", "val"):
            if split in teachers:
                aucs = ", ".join(_num(a) for a in teachers[split]["roc_auc"])
                lines.append(
                    f"Teachers' ROC-AUC on the {split} split: {aucs}; their ensemble "
                    f"{_num(teachers[split]['ensemble_roc_auc'])}."
                )
        lines.append("")
    lines += _calibration(manifest.get("calibration") or {})
    lines += [
        f"Training: {metrics.get('epochs')} epochs (early stopping on the "
        f"{metrics.get('stopped_on')} rows); rows per split: "
        + ", ".join(f"{k} {v}" for k, v in (metrics.get("rows") or {}).items())
        + ".",
        "",
        "Files: `weights.npz` (the MLP as trained), `manifest.json` (settings, data set, "
        "controller, calibration, test metrics), `metrics.json` (validation and test reports, the "
        "split, the per-epoch history), `model.onnx` (per query, calibrated logits), "
        "`deploy_21x21.onnx` (the deployment stack's value-map graph, "
        "`vamos_sim/affordance/export.py`), `training_curve.png`.",
        "",
    ]
    return "\n".join(lines)
