"""Per terrain kind: a shipped model's held-out ROC-AUC beside the repeatability of its labels.

    .venv/bin/python scripts/auc_repeatability.py hound datasets/hound_mix
    .venv/bin/python scripts/auc_repeatability.py spot datasets/spot_policy_mix

On the model's held-out **test** terrains (the split its ``metrics.json`` records), up to
``--failures`` failure rows and ``--successes`` success rows of each kind (drawn at random, seed
0) are rolled out again, as ``scripts/label_repeatability.py`` does: the same heading, the start
moved ``--shift-m`` metres in a random direction, the robot's registry controller
(``label_rollouts_batch``, yaw jitter 0). Per kind it prints

- ``test rows`` / ``failures``: the kind's labelled test rows and how many are failures;
- ``ROC-AUC``: the model's ``score`` on all of them (the deployed, calibrated path);
- ``same | success``, ``same | failure``: the share of second rollouts whose label came back
  (over all ``--repeats`` of them: each from its own moved start);
- ``repeat``: the share of the kind's rows whose label repeats, the two weighted by the kind's
  class mix (the rows are drawn per class, so failures are not too few to count);
- ``repeat AUC``: the ROC-AUC of the mean label of the ``--repeats`` second rollouts as a
  predictor of the first (with one, ``(same | success + same | failure) / 2``): what a model
  reaches that knows the outcomes of starts 2 cm away. Not a ceiling: a model's score is a
  probability, a few rollouts' mean a noisy estimate of it, and the estimate's ROC-AUC grows
  with ``--repeats`` towards that of the success probability itself, the true ceiling;
- ``model AUC here``: the model's ROC-AUC on the re-rolled rows alone (the same rows as the
  repeat AUC; per-class draws do not change a ROC-AUC's expectation).

With ``--shift-m 0`` every label must come back (the physics is deterministic).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from vamos_sim.affordance import load
from vamos_sim.affordance.metrics import roc_auc
from vamos_sim.data import load_dataset
from vamos_sim.data.rollouts import label_rollouts_batch
from vamos_sim.robots import get_robot

LABELS = ("timeout", "wall", "fall")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robot", help="a robot that ships an affordance model (hound, spot)")
    ap.add_argument("data", help="the model's data set directory")
    ap.add_argument("--terrains-dir", default="out/paper_1000", help="its terrain set")
    ap.add_argument("--shift-m", type=float, default=0.02)
    ap.add_argument("--failures", type=int, default=60, help="failure rows per kind")
    ap.add_argument("--successes", type=int, default=60, help="success rows per kind")
    ap.add_argument("--repeats", type=int, default=1, help="second rollouts per row")
    ap.add_argument("--batch", type=int, default=8, help="terrains per label_rollouts_batch")
    args = ap.parse_args()
    t0 = time.perf_counter()
    model = load(args.robot, robot=args.robot)
    spec = get_robot(args.robot)
    ds = load_dataset(args.data, terrains=args.terrains_dir)
    model_dir = spec.affordance_model
    assert model_dir is not None
    test = json.loads((model_dir / "metrics.json").read_text())["split"]["test"]
    c = ds.columns
    cause = np.asarray(c["cause"]).astype(str)
    t_all = np.asarray(c["terrain_index"], dtype=np.int64)
    rows = np.flatnonzero(np.isin(t_all, test) & np.isin(cause, LABELS) & c["valid"])
    y = np.asarray(c["success"], dtype=bool)[rows] & (cause[rows] == "timeout")
    kind = np.asarray(c["kind"]).astype(str)[rows]
    p = _scores(model, ds, rows)

    rng = np.random.default_rng(0)
    picked = []
    for k in np.unique(kind):
        for cls, n in ((False, args.failures), (True, args.successes)):
            pool = np.flatnonzero((kind == k) & (y == cls))
            picked.append(rng.choice(pool, min(n, len(pool)), replace=False))
    pick = np.sort(np.concatenate(picked))
    again = np.stack([_roll_again(spec, ds, rows[pick], args, rng) for _ in range(args.repeats)])
    kept = np.isfinite(again).all(0)  # (rows,): every second rollout carries a label
    print(
        f"{args.robot}: {int(kept.sum())} of {len(pick)} test rows rolled again {args.repeats} x "
        f"from starts moved {args.shift_m} m ({time.perf_counter() - t0:.0f} s)"
    )
    head = (
        "| kind | test rows | failures | ROC-AUC | same \\| success | same \\| failure | repeat "
        "| repeat AUC | model AUC here |"
    )
    print(head)
    print("|" + "---|" * 9)
    for k in ["all", *np.unique(kind)]:
        in_k = np.ones(len(rows), bool) if k == "all" else kind == k
        sel = in_k[pick] & kept
        first, second = y[pick][sel], again[:, sel]  # (n,), (repeats, n) 1.0 / 0.0
        same = {cls: _share(second[:, first == cls] == cls) for cls in (True, False)}
        rate = float(y[in_k].mean())
        repeat = sum(w * same[cls] for cls, w in ((True, rate), (False, 1 - rate)) if w > 0)
        rep_auc = roc_auc(first, second.mean(0))
        auc, here = roc_auc(y[in_k], p[in_k]), roc_auc(first, p[pick][sel])
        print(
            f"| {k} | {int(in_k.sum())} | {int((~y[in_k]).sum())} | {_f(auc)} "
            f"| {_f(same[True])} ({int(first.sum())}) | {_f(same[False])} ({int((~first).sum())}) "
            f"| {_f(repeat)} | {_f(rep_auc)} | {_f(here)} |"
        )


def _share(a: np.ndarray) -> float:
    return float(a.mean()) if a.size else float("nan")


def _f(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v:.3f}"


def _scores(model, ds, rows: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The model's score of each row, terrain by terrain."""
    c = ds.columns
    t_of = np.asarray(c["terrain_index"], dtype=np.int64)[rows]
    p = np.empty(len(rows))
    for t in np.unique(t_of):
        sel = np.flatnonzero(t_of == t)
        ter = ds.terrain(int(t))
        pts = np.column_stack([c["x"][rows[sel]], c["y"][rows[sel]]])
        p[sel] = model.score(ter.heights, ter.cell_size, pts, c["heading"][rows[sel]])
    return p


def _roll_again(spec, ds, rows, args, rng) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(len(rows),) 1.0 / 0.0: the label of each row rolled out again from a moved start; NaN
    where the second rollout carries no label (off_map, start_fall, ...)."""
    c = ds.columns
    t_of = np.asarray(c["terrain_index"], dtype=np.int64)[rows]
    angle = rng.uniform(0.0, 2.0 * np.pi, len(rows))
    xy = np.column_stack([c["x"][rows], c["y"][rows]])
    xy = xy + args.shift_m * np.column_stack([np.cos(angle), np.sin(angle)])
    out = np.full(len(rows), np.nan)
    terrains = np.unique(t_of)
    for i in range(0, len(terrains), args.batch):
        group = terrains[i : i + args.batch]
        sels = [np.flatnonzero(t_of == t) for t in group]
        labs = label_rollouts_batch(
            spec,
            [ds.terrain(int(t)) for t in group],
            [xy[s] for s in sels],
            [np.asarray(c["heading"])[rows[s]] for s in sels],
            seed=0,
        )
        sel = np.concatenate(sels)  # the batch's rows, concatenated in this order
        ok = np.isin(np.asarray(labs.cause).astype(str), LABELS)
        out[sel] = np.where(ok, np.asarray(labs.success, dtype=float), np.nan)
    return out


if __name__ == "__main__":
    main()
