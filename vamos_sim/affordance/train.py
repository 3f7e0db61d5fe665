"""Training an affordance model from labelled rollouts.

The input is the data set's rollout columns plus a terrain accessor (``ds.columns``,
``ds.terrain``), so training does not depend on the file format:

- **Labels.** A row carries a label where ``valid`` and ``cause`` is one of
  :data:`LABEL_CAUSES` (``timeout``: success; ``wall``, ``fall``: failure); ``"invalid"`` and
  ``"off_map"`` carry none (driving off the terrain says nothing about it). ``"start_fall"`` rows
  (the robot could not even stand at the start: the settle phase failed) are *excluded* by
  default: the model answers "does the controller traverse from here, heading a" for a robot that
  arrives there moving, and a drop-in placement that topples measures the placement, not the
  controller (``start_fall="negative"`` counts them as failures instead).
- **Inputs.** Each row's crop (``_crop``) on its terrain, heading-frame, at the start position.
- **Split by terrain**, never by row, stratified by terrain kind: ``val_fraction`` and
  ``test_fraction`` of each kind's terrains (at least one each where a kind has three or more).
  A data set too small to hold out any terrain (fewer than three of every kind) still trains, for
  a smoke test, with a one-line warning naming the split's sizes: early stopping then watches the
  training rows (``metrics["stopped_on"] == "train"``) and there are no test metrics.
- **Objective.** ``classification``: binary cross-entropy on class-balanced batches (half
  successes, half failures, drawn with replacement). ``regression``: the paper's alternative,
  squared error of ``sigmoid(logit)`` against ``1 + return`` (returns are in [-1, 0]: 0 for a
  success, ``-gamma**(k-1)`` for a termination at step k), on the same balanced batches.
- **Augmentation.** A lateral mirror (the robots are left-right symmetric) and random unknown
  regions (a forward cut-off or a rectangle of the crop set unknown, as in a real local map),
  so the model has seen what it does not know.
- **Early stopping** on the validation loss (class-balanced), the best epoch's weights kept.
- **Distillation** (``teachers`` > 0): ``teachers`` models trained first, then the one that
  ships on the sigmoid of their mean logit for each augmented batch (the labels still pick the
  batches and the stopping epoch); the teachers' and their ensemble's ROC-AUC are reported.
- **Calibration** (``_calibration``): the offset of the class-balanced batches' prior shift
  (log odds of the training rows' success rate; classification only), then a temperature T
  fitted on the validation rows by NLL; the model carries both (``AffordanceModel.
  calibration``), its ``metrics["calibration"]`` the ECE before and after on each split. The
  weights are the trained ones: calibration changes no weight and draws no random number.
- **Metrics** (``metrics.report``) of the deployed score, ``sigmoid(logit / T + offset) x
  gate``, on the validation and test terrains, overall and per kind.
"""

from __future__ import annotations

import copy
import json
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import nn

from vamos_sim.affordance._calibration import Calibration, calibrate
from vamos_sim.affordance._crop import CropConfig, crop_inputs, prepare_map
from vamos_sim.affordance._features import _DiffNet
from vamos_sim.affordance._model import AffordanceModel
from vamos_sim.affordance._net import AffordanceNet
from vamos_sim.affordance.metrics import report
from vamos_sim.data.labels import LABEL_CAUSES
from vamos_sim.errors import ConfigError, check_field
from vamos_sim.logs import progress
from vamos_sim.terrain import Terrain

log = logging.getLogger(__name__)

REQUIRED_COLUMNS = ("terrain_index", "kind", "x", "y", "heading", "success", "valid", "cause")
"""Columns training reads (``returns`` too for the regression objective)."""

Objective = Literal["classification", "regression"]


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """How an affordance model is trained (the paper gives the MLP and the loss, not these)."""

    objective: Objective = "classification"
    """``classification`` (BCE on successes, the paper's choice) or ``regression`` (on
    discounted returns, the paper's alternative)."""
    crop: CropConfig = field(default_factory=CropConfig)
    """The crop geometry the model sees."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the MLP."""
    seed: int = 0
    """Seed of the split, the initial weights, the batches and the augmentation."""
    val_fraction: float = 0.15
    """Share of each kind's terrains held out for early stopping."""
    test_fraction: float = 0.15
    """Share of each kind's terrains held out for the test metrics."""
    start_fall: Literal["exclude", "negative"] = "exclude"
    """What ``start_fall`` rows are: excluded (default, see module doc) or failures."""
    batch_size: int = 512
    """Rows per gradient step."""
    lr: float = 1e-3
    """Adam learning rate."""
    weight_decay: float = 1e-5
    """Adam (L2) weight decay."""
    max_epochs: int = 80
    """Upper bound on epochs (an epoch is as many rows as the training split holds)."""
    patience: int = 10
    """Epochs without a better validation loss before stopping."""
    mirror: bool = True
    """Augment with the lateral mirror of the crop."""
    unknown_prob: float = 0.3
    """Share of training rows given a random unknown region."""
    difference_features: bool = True
    """Train on the crop plus the differences of neighbouring heights (a fixed linear map,
    folded into the first layer afterwards: the model is the same plain MLP either way)."""
    difference_lags: tuple[int, ...] = (1, 2)
    """Sample lags of the differences along the heading (``difference_transform``)."""
    backshift_m: tuple[float, ...] = (0.5, 1.0, 1.5)
    """Back-shift augmentation (``_backshift``): each training row is also a row this many
    metres further back along its heading, where that approach is flat; () for none."""
    teachers: int = 0
    """Distil from an ensemble: first train this many models (seeds ``seed + 1``, ...), then
    the model that ships on their mean prediction (logits averaged) for each augmented batch;
    the labels still choose the balanced batches and the early stopping. 0: train on the labels
    alone. Where a label flips when the start moves 2 cm (``scripts/label_repeatability.py``),
    one model fits part of that noise; an ensemble's mean fits less of it, and a student of one
    model's size keeps the speed (BENCHMARKS.md, "Distilled from five"). ``train-affordance``'s
    comparison of the other objective is trained the same way, teachers included."""
    threads: int = 1
    """torch threads while training (the CI machine has 2 cores, shared)."""

    def __post_init__(self) -> None:
        finite = math.isfinite
        rules = (  # (field, valid, the valid range)
            ("objective", self.objective in ("classification", "regression"),
             "'classification' or 'regression'"),
            ("start_fall", self.start_fall in ("exclude", "negative"), "'exclude' or 'negative'"),
            ("hidden", len(self.hidden) >= 1 and min(self.hidden) >= 1,
             "one or more layer widths, each >= 1"),
            ("val_fraction", 0 <= self.val_fraction < 1, "a share in [0, 1)"),
            ("test_fraction", 0 <= self.test_fraction < 1, "a share in [0, 1)"),
            # A balanced batch holds a success and a failure.
            ("batch_size", self.batch_size >= 2, "an integer >= 2"),
            ("lr", finite(self.lr) and self.lr > 0, "a number > 0"),
            ("weight_decay", finite(self.weight_decay) and self.weight_decay >= 0,
             "a number >= 0"),
            ("max_epochs", self.max_epochs >= 1, "an integer >= 1"),
            ("patience", self.patience >= 1, "an integer >= 1"),
            ("unknown_prob", 0 <= self.unknown_prob <= 1, "a share in [0, 1]"),
            ("teachers", self.teachers >= 0, "an integer >= 0"),
            ("threads", self.threads >= 1, "an integer >= 1"),
        )  # fmt: skip
        for name, ok, rule in rules:
            check_field(ok, name, rule, getattr(self, name))
        if self.val_fraction + self.test_fraction >= 1:
            raise ConfigError(
                f"val_fraction + test_fraction must be < 1 (the rest of each kind's terrains "
                f"trains), got {self.val_fraction} + {self.test_fraction}",
                "val_fraction",
                "test_fraction",
            )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (tuples as lists: what a manifest reads back)."""
        d: dict[str, Any] = json.loads(json.dumps(asdict(self)))
        return d


@dataclass(frozen=True, eq=False)
class Examples:
    """Labelled training rows as network inputs. N rows."""

    x: NDArray[np.float32]
    """(N, 2 S) crop inputs (``_crop.crop_inputs``)."""
    gate: NDArray[np.float32]
    """(N,) the unknown-footprint gate of each row (1 on a fully known terrain)."""
    success: NDArray[np.bool_]
    """(N,) the label."""
    target: NDArray[np.float32]
    """(N,) regression target ``1 + return`` in [0, 1] (``success`` as 0/1 where no return)."""
    terrain: NDArray[np.int64]
    """(N,) terrain index of each row."""
    kind: NDArray[np.str_]
    """(N,) terrain kind of each row."""
    row: NDArray[np.int64]
    """(N,) index of each row in the columns (-1 for an augmented row)."""
    xy: NDArray[np.float64]
    """(N, 2) start of each row, metres, terrain frame."""
    heading: NDArray[np.float64]
    """(N,) heading of each row, radians."""
    duration: NDArray[np.float64]
    """(N,) seconds until the rollout ended (the termination time of a failure)."""

    def take(self, sel: NDArray[np.bool_]) -> Examples:
        """The rows where ``sel``."""
        return Examples(**{k: getattr(self, k)[sel] for k in self.__dataclass_fields__})

    def concat(self, other: Examples) -> Examples:
        """These rows, then ``other``'s."""
        return Examples(
            **{
                k: np.concatenate([getattr(self, k), getattr(other, k)])
                for k in self.__dataclass_fields__
            }
        )


def labelled_rows(columns: Mapping[str, NDArray[Any]], start_fall: str) -> NDArray[np.bool_]:
    """(N,) rows that carry a label (module doc)."""
    missing = [c for c in REQUIRED_COLUMNS if c not in columns]
    if missing:
        raise ValueError(
            f"the data set has no column(s) {missing}; training needs {list(REQUIRED_COLUMNS)} "
            "(vamos_sim.data.load_dataset gives them)."
        )
    cause = np.asarray(columns["cause"]).astype(str)
    causes = (*LABEL_CAUSES, "start_fall") if start_fall == "negative" else LABEL_CAUSES
    ok = np.asarray(columns["valid"], dtype=bool) & np.isin(cause, causes)
    for c in ("x", "y", "heading"):
        ok &= np.isfinite(np.asarray(columns[c], dtype=np.float64))
    return ok


def cause_of(columns: Mapping[str, NDArray[Any]], rows: NDArray[np.intp]) -> NDArray[np.str_]:
    """The ``cause`` of ``rows`` as str."""
    return np.asarray(columns["cause"]).astype(str)[rows]


def build_examples(
    columns: Mapping[str, NDArray[Any]],
    terrain: Callable[[int], Terrain],
    crop: CropConfig,
    *,
    start_fall: str = "exclude",
) -> Examples:
    """Crop inputs of every labelled row, terrain by terrain (each terrain is read once)."""
    ok = labelled_rows(columns, start_fall)
    rows = np.flatnonzero(ok)
    if len(rows) == 0:
        raise ValueError("the data set has no labelled rows (all invalid, off_map or excluded).")
    t_idx = np.asarray(columns["terrain_index"], dtype=np.int64)[rows]
    x = np.empty((len(rows), 2 * crop.n_samples), dtype=np.float32)
    g = np.empty(len(rows), dtype=np.float32)
    for t in np.unique(t_idx):
        sel = np.flatnonzero(t_idx == t)
        ter = terrain(int(t))
        pts = np.column_stack([columns["x"][rows[sel]], columns["y"][rows[sel]]]).astype(np.float64)
        hd = np.asarray(columns["heading"], dtype=np.float64)[rows[sel]]
        x[sel], g[sel] = crop_inputs(
            crop, prepare_map(crop, ter.heights, ter.cell_size), ter.cell_size, pts, hd
        )
    success = np.asarray(columns["success"], dtype=bool)[rows] & (
        cause_of(columns, rows) == "timeout"
    )
    if "returns" in columns:
        ret = np.asarray(columns["returns"], dtype=np.float64)[rows]
        target = np.where(np.isfinite(ret), 1.0 + np.clip(ret, -1.0, 0.0), success)
    else:
        target = success.astype(np.float64)
    return Examples(
        x=x,
        gate=g,
        success=success,
        target=target.astype(np.float32),
        terrain=t_idx,
        kind=np.asarray(columns["kind"]).astype(str)[rows],
        row=rows.astype(np.int64),
        xy=np.column_stack([columns["x"], columns["y"]]).astype(np.float64)[rows],
        heading=np.asarray(columns["heading"], dtype=np.float64)[rows],
        duration=np.asarray(
            columns.get("duration_s", np.full(len(columns["x"]), np.nan)), dtype=np.float64
        )[rows],
    )


def split_terrains(
    terrain: NDArray[np.int64], kind: NDArray[np.str_], cfg: TrainConfig
) -> dict[str, NDArray[np.int64]]:
    """Terrain indices of the ``train`` / ``val`` / ``test`` splits, stratified by kind."""
    rng = np.random.default_rng([cfg.seed, 7])
    out: dict[str, list[int]] = {"train": [], "val": [], "test": []}
    for k in np.unique(kind):
        ts = rng.permutation(np.unique(terrain[kind == k]))
        n = len(ts)
        n_test, n_val = round(n * cfg.test_fraction), round(n * cfg.val_fraction)
        if n >= 3:
            n_test = max(n_test, 1 if cfg.test_fraction > 0 else 0)
            n_val = max(n_val, 1 if cfg.val_fraction > 0 else 0)
        n_test = min(n_test, max(n - 1, 0))
        n_val = min(n_val, max(n - 1 - n_test, 0))
        out["test"] += ts[:n_test].tolist()
        out["val"] += ts[n_test : n_test + n_val].tolist()
        out["train"] += ts[n_test + n_val :].tolist()
    return {k: np.sort(np.asarray(v, dtype=np.int64)) for k, v in out.items()}


def split_warning(
    split: Mapping[str, NDArray[np.int64]], ex: Examples, cfg: TrainConfig
) -> str | None:
    """One line naming the sizes of a ``split_terrains`` split that holds no validation or no
    test terrains, and what follows from it; None when both hold some."""
    if len(split["val"]) and len(split["test"]):
        return None
    sizes = ", ".join(
        f"{k} {len(v)} terrains ({int(np.isin(ex.terrain, v).sum())} rows)"
        for k, v in split.items()
    )
    follows = []
    if not len(split["val"]):
        follows.append("early stopping watches the training rows")
    if not len(split["test"]):
        follows.append("there are no test metrics")
    kinds, counts = np.unique(
        [str(ex.kind[ex.terrain == t][0]) for t in np.unique(ex.terrain)], return_counts=True
    )
    per_kind = ", ".join(f"{n} {k}" for k, n in zip(kinds, counts, strict=True))
    why = (
        f"each kind needs 3 or more terrains to hold one out (here {per_kind})"
        if counts.min() < 3
        else f"val_fraction {cfg.val_fraction}, test_fraction {cfg.test_fraction}"
    )
    return f"too few terrains to split: {sizes}; {' and '.join(follows)}; {why}"


def augment(
    x: torch.Tensor, crop: CropConfig, cfg: TrainConfig, gen: torch.Generator
) -> torch.Tensor:
    """Mirror and random unknown regions, on a (B, 2 S) batch (a new tensor)."""
    b, f, lat = x.shape[0], crop.n_forward, crop.n_lateral
    v = x.reshape(b, 2, f, lat).clone()
    if cfg.mirror:
        flip = torch.rand(b, generator=gen) < 0.5
        v[flip] = v[flip].flip(-1)
    if cfg.unknown_prob > 0:
        hit = torch.rand(b, generator=gen) < cfg.unknown_prob
        n = int(hit.sum())
        if n:
            fi = torch.arange(f)[None, :, None]
            li = torch.arange(lat)[None, None, :]
            cut = torch.randint(1, f + 1, (n, 1, 1), generator=gen)
            f0 = torch.randint(0, f, (n, 1, 1), generator=gen)
            f1 = f0 + torch.randint(1, f + 1, (n, 1, 1), generator=gen)
            l0 = torch.randint(0, lat, (n, 1, 1), generator=gen)
            l1 = l0 + torch.randint(1, lat + 1, (n, 1, 1), generator=gen)
            rect = (fi >= f0) & (fi < f1) & (li >= l0) & (li < l1)
            use_cut = torch.rand(n, 1, 1, generator=gen) < 0.5
            unknown = torch.where(use_cut, fi >= cut, rect)  # (n, F, L)
            sub = v[hit]
            sub[:, 0][unknown] = 0.0
            sub[:, 1][unknown] = 0.0
            v[hit] = sub
    return v.reshape(b, -1)


def _loss(
    logits: torch.Tensor, y: torch.Tensor, target: torch.Tensor, objective: str
) -> torch.Tensor:
    if objective == "classification":
        return F.binary_cross_entropy_with_logits(logits, y)
    return F.mse_loss(torch.sigmoid(logits), target)


def balanced_loss(net: nn.Module, ex: Examples, objective: str) -> float:
    """Class-balanced loss (mean of the per-class means) over ``ex``, no gradient."""
    with torch.no_grad():
        z = net(torch.from_numpy(ex.x))
        y = torch.from_numpy(ex.success.astype(np.float32))
        t = torch.from_numpy(ex.target)
        if objective == "classification":
            per = F.binary_cross_entropy_with_logits(z, y, reduction="none")
        else:
            per = (torch.sigmoid(z) - t) ** 2
        parts = [per[y == c].mean() for c in (0.0, 1.0) if bool((y == c).any())]
        return float(torch.stack(parts).mean())


def logits(net: nn.Module, ex: Examples) -> NDArray[np.float64]:
    """(N,) the network's logit of each row, float64."""
    with torch.no_grad():
        return np.asarray(net(torch.from_numpy(ex.x)).numpy(), dtype=np.float64)


def scores(
    net: nn.Module, ex: Examples, calibration: Calibration | None = None
) -> NDArray[np.float64]:
    """The deployed score of each row: sigmoid(calibrated logit) x gate (uncalibrated without
    ``calibration``)."""
    z = logits(net, ex)
    if calibration is not None:
        z = calibration.logits(z)
    return np.asarray(1.0 / (1.0 + np.exp(-z)) * ex.gate)


@dataclass(frozen=True, eq=False)
class TrainResult:
    """A trained model and how it did."""

    model: AffordanceModel
    """The model (best validation epoch)."""
    metrics: dict[str, Any]
    """``{"val": report, "test": report}`` (``metrics.report`` of the calibrated score; a split
    without rows has none), row counts, epochs, ``stopped_on``: the rows early stopping watched
    (``"val"``, or ``"train"`` when there were no validation terrains), and ``calibration``
    (``Calibration.to_dict``: T, offset, ECE before and after)."""
    split: dict[str, list[int]]
    """Terrain indices of each split."""
    history: list[dict[str, float]]
    """Per epoch: train loss, validation loss."""
    wall_s: float
    """Training wall time, seconds (examples built outside this)."""


def train_on_examples(
    ex: Examples,
    cfg: TrainConfig,
    *,
    robot: str,
    terrain: Callable[[int], Terrain] | None = None,
    warn_split: bool = True,
) -> TrainResult:
    """Split ``ex`` by terrain, train with early stopping, evaluate (module doc). terrain: the
    accessor, for the back-shift augmentation of the training rows (``_backshift``); without it
    there is none. warn_split: log the warning of a split without validation or test terrains
    (``split_warning``)."""
    t0 = time.perf_counter()
    split = split_terrains(ex.terrain, ex.kind, cfg)
    warning = split_warning(split, ex, cfg)
    if warning and warn_split:
        log.warning("%s", warning)
    parts = {k: ex.take(np.isin(ex.terrain, v)) for k, v in split.items()}
    tr, va = parts["train"], parts["val"]
    if len(tr.success) == 0:
        raise ValueError("no training rows after the split; give the data set more terrains.")
    if terrain is not None and cfg.backshift_m:
        from vamos_sim.affordance._backshift import backshift

        extra = backshift(tr, terrain, cfg, robot=robot)
        log.info("back-shift: %d extra training rows from %d", len(extra.success), len(tr.success))
        tr = tr.concat(extra)
    stopped_on = "val" if len(va.success) else "train"
    if stopped_on == "train":
        va = tr  # a tiny set (fewer than 3 terrains of every kind): early-stop on training rows
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    teachers: list[AffordanceNet] = []
    try:
        for k in range(cfg.teachers):
            seed = cfg.seed + 1 + k
            teachers.append(_fit(tr, va, replace(cfg, seed=seed), val_name=stopped_on)[0])
            log.info("teacher %d of %d trained", k + 1, cfg.teachers)
        teacher = _Mean(teachers) if teachers else None
        net, history = _fit(tr, va, cfg, teacher, val_name=stopped_on)
    finally:
        torch.set_num_threads(threads)
    metrics: dict[str, Any] = {}
    if teachers:
        metrics["teachers"] = {
            name: {
                "roc_auc": [
                    report(p.success, scores(t, p), p.kind)["all"]["roc_auc"] for t in teachers
                ],
                "ensemble_roc_auc": report(p.success, scores(_Mean(teachers), p), p.kind)["all"][
                    "roc_auc"
                ],
            }
            for name, p in (("val", parts["val"]), ("test", parts["test"]))
            if len(p.success)
        }
    calibration = calibrate(
        {
            name: (logits(net, parts[name]), parts[name].gate, parts[name].success)
            for name in ("val", "test")
        },
        success_rate=float(parts["train"].success.mean()),
        prior_shift=cfg.objective == "classification",  # _calibration's module doc
    )
    log.info(
        "calibration: temperature %.4f, offset %.4f (%s)",
        calibration.temperature,
        calibration.offset,
        calibration.fit.get("fitted_on") or calibration.fit.get("note"),
    )
    for name in ("val", "test"):
        part = parts[name]
        if len(part.success):
            metrics[name] = report(part.success, scores(net, part, calibration), part.kind)
    metrics["rows"] = {k: len(v.success) for k, v in parts.items()}
    metrics["epochs"] = len(history)
    metrics["stopped_on"] = stopped_on
    metrics["calibration"] = calibration.to_dict()
    model = AffordanceModel(
        net, cfg.crop, robot=robot, objective=cfg.objective, calibration=calibration
    )
    return TrainResult(
        model=model,
        metrics=metrics,
        split={k: v.tolist() for k, v in split.items()},
        history=history,
        wall_s=time.perf_counter() - t0,
    )


_WATCHED = {"val": "val", "train": "val = train rows"}
"""How the epoch log lines name the rows early stopping watches."""


class _Mean(nn.Module):
    """An ensemble: the mean logit of its members."""

    def __init__(self, members: list[AffordanceNet]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.stack([m(x) for m in self.members]).mean(0)


def _fit(
    tr: Examples,
    va: Examples,
    cfg: TrainConfig,
    teacher: nn.Module | None = None,
    *,
    val_name: str = "val",
) -> tuple[AffordanceNet, list[dict[str, float]]]:
    """Adam on balanced batches with augmentation; early stopping on the validation loss. With
    a ``teacher``, the targets of each batch are its probabilities on the augmented batch.
    val_name: what ``va`` is, in the log lines (``"train"``: the training rows themselves)."""
    gen = torch.Generator().manual_seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    net: nn.Module = (
        _DiffNet(cfg.crop, cfg.hidden, cfg.difference_lags)
        if cfg.difference_features
        else AffordanceNet(tr.x.shape[1], cfg.hidden)
    )
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    x = torch.from_numpy(tr.x)
    y = torch.from_numpy(tr.success.astype(np.float32))
    t = torch.from_numpy(tr.target)
    pos, neg = torch.nonzero(y > 0.5).ravel(), torch.nonzero(y < 0.5).ravel()
    steps = max(1, len(y) // cfg.batch_size)
    best, best_state, since, history = math.inf, copy.deepcopy(net.state_dict()), 0, []
    # Early stopping may end it sooner: the time left shown is that of max_epochs.
    bar = progress(cfg.max_epochs, desc="train-affordance", unit="epoch")
    for epoch in range(cfg.max_epochs):
        net.train()
        total = 0.0
        for _ in range(steps):
            idx = _balanced_batch(pos, neg, cfg.batch_size, gen)
            xa = augment(x[idx], cfg.crop, cfg, gen)
            yb, tb = y[idx], t[idx]
            if teacher is not None:
                with torch.no_grad():
                    yb = tb = torch.sigmoid(teacher(xa))
            loss = _loss(net(xa), yb, tb, cfg.objective)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item()
        net.eval()
        val = balanced_loss(net, va, cfg.objective)
        history.append({"epoch": epoch, "train_loss": total / steps, "val_loss": val})
        log.info("epoch %d: train %.4f  %s %.4f", epoch, total / steps, _WATCHED[val_name], val)
        bar.update()
        if val < best - 1e-5:
            best, best_state, since = val, copy.deepcopy(net.state_dict()), 0
        else:
            since += 1
            if since >= cfg.patience:
                break
    bar.close()
    net.load_state_dict(best_state)
    plain = net.fold() if isinstance(net, _DiffNet) else net
    assert isinstance(plain, AffordanceNet)
    return plain.eval(), history


def _balanced_batch(
    pos: torch.Tensor, neg: torch.Tensor, size: int, gen: torch.Generator
) -> torch.Tensor:
    """``size`` row indices, half successes and half failures (with replacement)."""
    if len(pos) == 0 or len(neg) == 0:
        pool = pos if len(neg) == 0 else neg
        return pool[torch.randint(0, len(pool), (size,), generator=gen)]
    half = size // 2
    return torch.cat(
        [
            pos[torch.randint(0, len(pos), (half,), generator=gen)],
            neg[torch.randint(0, len(neg), (size - half,), generator=gen)],
        ]
    )


def train_affordance(
    columns: Mapping[str, NDArray[Any]],
    terrain: Callable[[int], Terrain],
    cfg: TrainConfig,
    *,
    robot: str,
) -> TrainResult:
    """Build the examples from rollout columns and a terrain accessor, then train (module doc).

    columns: the data set's columns (``REQUIRED_COLUMNS``; ``returns`` for regression), one
    entry per rollout. terrain: ``terrain_index -> Terrain``. robot: the robot the labels are of.
    """
    ex = build_examples(columns, terrain, cfg.crop, start_fall=cfg.start_fall)
    return train_on_examples(ex, cfg, robot=robot, terrain=terrain)
