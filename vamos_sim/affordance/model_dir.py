"""A model directory: train one robot's affordance model from a data set and write it (what
``vamos-sim train-affordance`` does; the command, ``vamos_sim/viz/_cli_train.py``, prints
:func:`summary` and draws the training curve).

Writes ``--out DIR`` (an output of format ``"vamos-sim affordance model"``): ``weights.npz``,
``manifest.json`` (robot, crop, architecture, calibration (temperature, offset, ECE before and
after: ``_calibration``), training command, seed, the data set manifest's hash, the controller,
test metrics, and with ``--compare`` the other objective's test metrics on the same split),
``metrics.json`` (validation and test reports, per kind, the split and the per-epoch history),
``model.onnx`` and ``deploy_21x21.onnx`` (``export``, calibrated), ``README.md`` (``_readme``:
the command, the data set, the metrics per kind, the calibration); the command line adds
``training_curve.png``. A ``NOTES.md`` beside them is nobody's: kept by ``--force``.

A re-run into a finished model of the same robot, data set and settings has nothing to do and
says so (exit 0); an unfinished one is trained again from the start (training keeps no
checkpoint). Other settings are refused, naming what changed (``train.max_epochs: 80 -> 2``),
unless ``--force``, which removes the files above (``OWNED``) and trains again (with the same
settings too).
"""

from __future__ import annotations

import hashlib
import json
import logging
import shlex
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import tyro

from vamos_sim._changes import describe_changes
from vamos_sim.affordance._model import FORMAT, FORMAT_VERSION, WEIGHTS
from vamos_sim.affordance._readme import model_readme
from vamos_sim.affordance.export import export_deploy_onnx, export_query_onnx
from vamos_sim.affordance.metrics import json_ready
from vamos_sim.affordance.train import (
    Objective,
    TrainConfig,
    TrainResult,
    build_examples,
    train_on_examples,
)
from vamos_sim.errors import UserError
from vamos_sim.outputs import (
    atomic_write,
    prepare_output,
    remove_owned,
    write_json,
    write_manifest,
)
from vamos_sim.robots import check_robot

log = logging.getLogger(__name__)

OWNED = (
    WEIGHTS,
    "metrics.json",
    "model.onnx",
    "deploy_21x21.onnx",
    "README.md",
    "training_curve.png",
)
"""Files a model directory holds besides its manifest (the last: the curve drawn from
``metrics.json`` by the command, ``vamos_sim/viz/_cli_train.py``, and ``figures training``)."""


@dataclass(frozen=True)
class TrainAffordanceConfig:
    """``vamos-sim train-affordance --robot hound --data DIR --out PATH``."""

    robot: str
    """The robot whose labels the data set holds (a registered robot: ``vamos-sim robots
    list``); checked against the data set's manifest."""
    data: Path
    """A data set directory (``vamos_sim.data.load_dataset``)."""
    out: Path
    """The model directory to write."""
    train: Annotated[TrainConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=TrainConfig)
    """Training settings (``--objective``, ``--seed``, ``--max-epochs``, ...)."""
    compare: bool = True
    """Also train the other objective on the same split and record its test metrics."""
    force: bool = False
    """Replace an affordance model made with other settings at ``--out`` (or train the same
    model again); its files only (module doc)."""


def manifest_hash(manifest: dict[str, Any]) -> str:
    """sha256 of a manifest's canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(manifest, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _load(path: Path) -> Any:
    from vamos_sim.data import load_dataset

    return load_dataset(path)


def _other(objective: Objective) -> Objective:
    return "regression" if objective == "classification" else "classification"


def _test_summary(result: TrainResult) -> dict[str, Any]:
    test = result.metrics.get("test", {})
    return {
        "all": test.get("all"),
        "per_kind": {k: v for k, v in test.get("per_kind", {}).items()},
        "rows": result.metrics.get("rows"),
        "epochs": result.metrics.get("epochs"),
        **({"teachers": result.metrics["teachers"]} if "teachers" in result.metrics else {}),
        "wall_s": round(result.wall_s, 2),
    }


def train_affordance(cfg: TrainAffordanceConfig) -> TrainResult | None:
    """Train, evaluate, export (``write_model`` on the data set ``cfg.data``); the model
    directory is complete only at the end. None: ``cfg.out`` already held this model."""
    check_robot(cfg.robot)
    ds = _load(cfg.data)
    command = "vamos-sim train-affordance " + shlex.join(
        sys.argv[2:] if sys.argv[1:2] == ["train-affordance"] else []
    )
    return write_model(
        cfg.out, ds, cfg.train, robot=cfg.robot, data=str(cfg.data), command=command,
        compare=cfg.compare, force=cfg.force,
    )  # fmt: skip


def summary(out: Path, robot: str, train: TrainConfig, result: TrainResult | None) -> str:
    """The line a command prints after ``write_model(out, ..., train, robot=robot)`` returned
    ``result``: what it wrote, or that the model was there already."""
    if result is None:
        return (
            f"{out} already holds this model, finished (same robot, data set and settings): "
            "nothing to do (--force trains it again)"
        )
    test = result.metrics.get("test")
    said = f"test ROC-AUC {test['all']['roc_auc']}" if test else "no test terrains, no test metrics"
    return f"wrote {out}: {robot} {train.objective}, {said}"


def write_model(
    out: Path,
    ds: Any,
    train: TrainConfig,
    *,
    robot: str,
    data: str,
    command: str,
    compare: bool = True,
    force: bool = False,
) -> TrainResult | None:
    """Train on a data set (anything with ``columns``, ``terrain(i)`` and ``manifest``), then
    write the model directory ``out`` (module doc). Returns the training result, or None when
    ``out`` already holds this model, finished (nothing to do)."""
    manifest = dict(getattr(ds, "manifest", {}) or {})
    if manifest.get("robot") not in (None, robot):
        raise UserError(
            f"--data {data!r} holds labels of robot {manifest.get('robot')!r}, not "
            f"--robot {robot!r}; give that robot's data set."
        )
    settings = {
        "robot": robot,
        "data": data,
        "data_manifest_sha256": manifest_hash(manifest),
        "train": train.to_dict(),
    }

    def changes(found: dict[str, Any]) -> str | None:
        diff = describe_changes(found.get("settings"), settings)
        if diff is None and force and found.get("complete"):
            return "the same settings; --force trains it again"
        return diff

    prep = prepare_output(out, FORMAT, force=force, owned=list(OWNED), changes=changes)
    if prep.state == "resume" and (prep.manifest or {}).get("complete"):
        return None
    if prep.state == "resume":
        log.info("%s: an unfinished model of these settings; training it again from the start", out)
        remove_owned(out, list(OWNED))
    write_manifest(out, FORMAT, FORMAT_VERSION, complete=False, settings=settings)

    t0 = time.perf_counter()
    ex = build_examples(ds.columns, ds.terrain, train.crop, start_fall=train.start_fall)
    build_s = time.perf_counter() - t0
    log.info("%d labelled rows (%.1f s to crop)", len(ex.success), build_s)
    result = train_on_examples(ex, train, robot=robot, terrain=ds.terrain)
    comparison = None
    if compare:
        other = train_on_examples(
            ex,
            replace(train, objective=_other(train.objective)),
            robot=robot,
            terrain=ds.terrain,
            warn_split=False,  # the same split: said once, above
        )
        comparison = {
            "objective": other.model.objective,
            "test": _test_summary(other),
            "calibration": other.model.calibration.to_dict(),
        }

    model = result.model
    export_query_onnx(model, out / "model.onnx")
    export_deploy_onnx(model, out / "deploy_21x21.onnx")
    write_json(
        out / "metrics.json",
        json_ready({"metrics": result.metrics, "split": result.split, "history": result.history}),
    )
    fields = json_ready(
        {
            "complete": True,
            "settings": settings,
            "training_command": command,
            "seed": train.seed,
            "data_manifest_sha256": settings["data_manifest_sha256"],
            "data_manifest": {k: v for k, v in manifest.items() if k != "shards"},
            "controller": {
                k: manifest.get(k)
                for k in ("controller", "controller_id", "controller_hash")
                if k in manifest
            },
            "data_counts": manifest.get("counts"),
            "test": _test_summary(result),
            "comparison": comparison,
            "crop_s": round(build_s, 2),
        }
    )
    readme = model_readme(json_ready({**fields, **model.describe()}), json_ready(result.metrics))
    atomic_write(out / "README.md", readme.encode("utf-8"))
    model.save(out, **fields)
    return result
