"""Evaluation metrics of a traversability score against success labels (numpy, no sklearn).

All take ``y`` (N,) bool labels (True = success) and ``p`` (N,) scores in [0, 1].
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import rankdata

ECE_BINS = 15
"""Equal-width probability bins of the expected calibration error: 15, the choice of Guo et al.
2017 (temperature scaling) and of most reports since (10 before 2026-12-18: on the shipped
models the two differ by < 0.002)."""


def roc_auc(y: ArrayLike, p: ArrayLike) -> float:
    """Area under the ROC curve: P(score of a random success > score of a random failure),
    ties counting one half (Mann-Whitney U over average ranks). NaN if one class is absent."""
    yy = np.asarray(y, dtype=bool)
    n_pos, n_neg = int(yy.sum()), int((~yy).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(np.asarray(p, dtype=np.float64))
    return float((ranks[yy].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def brier(y: ArrayLike, p: ArrayLike) -> float:
    """Mean squared error of the score against the 0/1 label."""
    return float(np.mean((np.asarray(p, dtype=np.float64) - np.asarray(y, dtype=np.float64)) ** 2))


def calibration_error(y: ArrayLike, p: ArrayLike, bins: int = ECE_BINS) -> float:
    """Expected calibration error: sum over equal-width bins of (bin share) x |mean score -
    success rate| (the last bin includes 1.0)."""
    pp = np.asarray(p, dtype=np.float64)
    yy = np.asarray(y, dtype=np.float64)
    idx = np.minimum((pp * bins).astype(int), bins - 1)
    total = 0.0
    for b in range(bins):
        sel = idx == b
        if sel.any():
            total += sel.mean() * abs(pp[sel].mean() - yy[sel].mean())
    return float(total)


def summary(y: ArrayLike, p: ArrayLike, threshold: float = 0.5) -> dict[str, float]:
    """accuracy, balanced_accuracy (mean of the two class recalls), roc_auc, brier, ece, n,
    positive_rate; the first two at ``threshold``."""
    yy = np.asarray(y, dtype=bool)
    pp = np.asarray(p, dtype=np.float64)
    pred = pp >= threshold
    recalls = [float(np.mean(pred[yy == c] == c)) for c in (True, False) if (yy == c).any()]
    return {
        "n": len(yy),
        "positive_rate": float(yy.mean()) if len(yy) else float("nan"),
        "accuracy": float(np.mean(pred == yy)) if len(yy) else float("nan"),
        "balanced_accuracy": float(np.mean(recalls)) if recalls else float("nan"),
        "roc_auc": roc_auc(yy, pp),
        "brier": brier(yy, pp) if len(yy) else float("nan"),
        "ece": calibration_error(yy, pp) if len(yy) else float("nan"),
    }


def report(y: ArrayLike, p: ArrayLike, kinds: Sequence[str] | ArrayLike) -> dict[str, Any]:
    """``{"all": summary, "per_kind": {kind: summary}}`` (kinds: (N,) terrain kind per row)."""
    k = np.asarray(kinds).astype(str)
    yy, pp = np.asarray(y, dtype=bool), np.asarray(p, dtype=np.float64)
    return {
        "all": summary(yy, pp),
        "per_kind": {str(kind): summary(yy[k == kind], pp[k == kind]) for kind in np.unique(k)},
    }


def json_ready(obj: Any) -> Any:
    """Replace NaN floats by None, recursively (manifests are strict JSON)."""
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_ready(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
