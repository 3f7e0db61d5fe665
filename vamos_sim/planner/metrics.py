"""Offline path metrics (appendix "Additional Quantitative Results").

Every metric takes ``(pred, target)``: single paths ``(k, D)`` or batches ``(B, k, D)`` (D = 2
for pixel or ground paths; any D works). A batch of one broadcasts against a batch of B. Single
paths give a ``float``, batches a ``(B,)`` array. Distances are Euclidean, in the units of the
points (normalised image units, pixels or metres).

- :func:`mean_l2`, :func:`max_l2`: mean / max over points of ``|pred_i - target_i|``; the two
  paths must have the same number of points.
- :func:`last_point_error`: ``|pred_-1 - target_-1|``; lengths may differ.
- :func:`frechet`: discrete Frechet distance (Eiter & Mannila 1994), "similar to a max";
  lengths may differ (e.g. a 5-point prediction against the dense trajectory).
- :func:`dtw`: dynamic time warping, the minimum over monotone warping paths of the summed point
  distances, **normalised by max(n, m)** (the longer path's point count), "similar to a mean": two
  equal-length paths offset by a constant c score exactly c. ``normalise=False`` gives the sum.

Frechet and DTW fill their dynamic-programming grid one anti-diagonal at a time, vectorised over
the batch and the diagonal: n + m - 1 numpy steps per call, whatever B is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _pair(
    pred: ArrayLike, target: ArrayLike, *, same_length: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    """Both as (B, k, D) float64 with a common B; and whether both were single paths."""
    p = np.asarray(pred, dtype=np.float64)
    t = np.asarray(target, dtype=np.float64)
    for name, a in (("pred", p), ("target", t)):
        if a.ndim not in (2, 3) or a.shape[-2] == 0:
            raise ValueError(
                f"{name} must be a path (k, D) or a batch (B, k, D) with k >= 1, got {a.shape}."
            )
    single = p.ndim == 2 and t.ndim == 2
    p3, t3 = (p[None] if p.ndim == 2 else p), (t[None] if t.ndim == 2 else t)
    if p3.shape[-1] != t3.shape[-1]:
        raise ValueError(f"pred and target points differ in dimension: {p.shape} vs {t.shape}.")
    if same_length and p3.shape[1] != t3.shape[1]:
        raise ValueError(
            f"pred and target must have the same number of points here, got {p3.shape[1]} and "
            f"{t3.shape[1]}; use frechet or dtw to compare paths of different lengths."
        )
    if p3.shape[0] != t3.shape[0] and 1 not in (p3.shape[0], t3.shape[0]):
        raise ValueError(
            f"pred and target batches differ: {p3.shape[0]} and {t3.shape[0]} paths; give equal "
            "batch sizes, or one path (or a batch of one) to compare against every path."
        )
    b = np.broadcast_shapes(p3.shape[:1], t3.shape[:1])
    p3 = np.broadcast_to(p3, b + p3.shape[1:])
    t3 = np.broadcast_to(t3, b + t3.shape[1:])
    return p3, t3, single


def _out(v: NDArray[np.float64], single: bool) -> float | NDArray[np.float64]:
    return float(v[0]) if single else v


def mean_l2(pred: ArrayLike, target: ArrayLike) -> float | NDArray[np.float64]:
    """Mean over points of the L2 error; (k, D) x (k, D) -> float, (B, k, D) -> (B,)."""
    p, t, single = _pair(pred, target, same_length=True)
    return _out(np.linalg.norm(p - t, axis=-1).mean(axis=-1), single)


def max_l2(pred: ArrayLike, target: ArrayLike) -> float | NDArray[np.float64]:
    """Max over points of the L2 error; (k, D) x (k, D) -> float, (B, k, D) -> (B,)."""
    p, t, single = _pair(pred, target, same_length=True)
    return _out(np.linalg.norm(p - t, axis=-1).max(axis=-1), single)


def last_point_error(pred: ArrayLike, target: ArrayLike) -> float | NDArray[np.float64]:
    """L2 distance between the last points; lengths may differ."""
    p, t, single = _pair(pred, target, same_length=False)
    return _out(np.linalg.norm(p[:, -1] - t[:, -1], axis=-1), single)


def _pairwise(p: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """(B, n, D), (B, m, D) -> (B, n, m) Euclidean distances."""
    return np.linalg.norm(p[:, :, None, :] - t[:, None, :, :], axis=-1)


def _antidiagonal_dp(cost: NDArray[np.float64], kind: str) -> NDArray[np.float64]:
    """Fill the (B, n+1, m+1) grid with inf borders and ``acc[0, 0] = 0``, diagonal by diagonal.

    kind ``"frechet"``: acc[i, j] = max(cost, min(three predecessors));
    kind ``"dtw"``: acc[i, j] = cost + min(three predecessors). Returns acc[:, n, m], (B,).
    """
    b, n, m = cost.shape
    acc = np.full((b, n + 1, m + 1), np.inf)
    acc[:, 0, 0] = 0.0
    for s in range(2, n + m + 1):  # i + j = s with 1 <= i <= n, 1 <= j <= m
        i = np.arange(max(1, s - m), min(n, s - 1) + 1)
        j = s - i
        best = np.minimum(np.minimum(acc[:, i - 1, j], acc[:, i - 1, j - 1]), acc[:, i, j - 1])
        c = cost[:, i - 1, j - 1]
        acc[:, i, j] = np.maximum(c, best) if kind == "frechet" else c + best
    return acc[:, n, m]


def frechet(pred: ArrayLike, target: ArrayLike) -> float | NDArray[np.float64]:
    """Discrete Frechet distance; (n, D) x (m, D) -> float, (B, n, D) x (B, m, D) -> (B,)."""
    p, t, single = _pair(pred, target, same_length=False)
    return _out(_antidiagonal_dp(_pairwise(p, t), "frechet"), single)


def dtw(
    pred: ArrayLike, target: ArrayLike, *, normalise: bool = True
) -> float | NDArray[np.float64]:
    """Dynamic time warping distance divided by max(n, m) (``normalise=False``: the raw sum);
    (n, D) x (m, D) -> float, (B, n, D) x (B, m, D) -> (B,)."""
    p, t, single = _pair(pred, target, same_length=False)
    total = _antidiagonal_dp(_pairwise(p, t), "dtw")
    if normalise:
        total = total / max(p.shape[1], t.shape[1])
    return _out(total, single)
