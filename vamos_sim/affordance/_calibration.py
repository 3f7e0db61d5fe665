"""Calibration of an affordance model's score: ``sigmoid(logit / T + offset) x gate``.

Training draws class-balanced batches (half successes, half failures, ``train``), so the
network's logit is that of a world where success has prior 0.5; the data's success rate is
0.81 (Hound) to 0.93 (Spot). Two numbers turn it into a probability on the data:

- ``offset``, the **prior-shift correction**: the log odds ``log(pi / (1 - pi))`` of the training
  rows' success rate ``pi`` (Bayes' rule for a classifier trained at another prior: the
  logit moves by the difference of the priors' log odds). Counted, not fitted.
- ``temperature`` T, **temperature scaling** (Guo et al. 2017): one scalar dividing the logit,
  fitted on the validation split by minimising the negative log-likelihood of the deployed score
  (a bounded 1-D search over log T in float64, :func:`fit_calibration`).

Why both (measured on the shipped models, 15-bin ECE of the test split): temperature alone
cannot move a score across 0.5, so it cannot undo the prior shift; it made Hound's ECE worse
(0.065 -> 0.074) and left Spot's at 0.16; with the offset first, T brings both under 0.02.

The offset is for the ``classification`` objective only: the ``regression`` objective's sigmoid
fits ``1 + return`` (high for a late failure), not the log odds at an even prior, and is already
optimistic; with the offset its ECE rose (Hound 0.033 -> 0.119), so it gets the temperature alone
(``prior_shift=False``).

A model directory whose manifest holds no ``calibration`` loads as ``T = 1``, ``offset = 0``:
the score it gave before calibration existed (:meth:`Calibration.of_manifest`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

T_BOUNDS = (0.05, 20.0)
"""The temperature's search interval (a fitted T at either end is logged as suspect)."""
PRIOR_CLIP = 1e-4
"""The training success rate is clipped to ``[PRIOR_CLIP, 1 - PRIOR_CLIP]`` before its log odds
(a split of one class would otherwise give an infinite offset)."""


@dataclass(frozen=True, eq=False)
class Calibration:
    """How a logit becomes the deployed probability: ``sigmoid(logit / temperature + offset)``
    (module doc). The default is the identity (an uncalibrated model)."""

    temperature: float = 1.0
    """T > 0, dimensionless: the logit is divided by it (fitted on the validation split)."""
    offset: float = 0.0
    """Added to the scaled logit, log odds: the prior-shift correction (module doc)."""
    fit: Mapping[str, Any] = field(default_factory=dict)
    """How it was fitted and what it did (JSON-ready: ``method``, ``fitted_on``, the training
    success rate, ECE before and after on each split); {} for the identity."""

    def __post_init__(self) -> None:
        t, b = self.temperature, self.offset
        if not (math.isfinite(t) and t > 0 and math.isfinite(b)):
            raise ValueError(
                f"calibration needs a finite temperature > 0 and a finite offset, got "
                f"temperature {t!r}, offset {b!r}; fit it again (`vamos-sim train-affordance`)."
            )

    @property
    def identity(self) -> bool:
        """Whether it leaves the logit as it is."""
        return self.temperature == 1.0 and self.offset == 0.0

    def logits(self, z: ArrayLike) -> NDArray[np.float64]:
        """(N,) network logits -> (N,) calibrated logits, float64 (what the fit and the metrics
        use; the model's layers fold the same two numbers into its last layer)."""
        return np.asarray(z, dtype=np.float64) / self.temperature + self.offset

    def to_dict(self) -> dict[str, Any]:
        """The manifest's ``calibration`` block."""
        return {"temperature": self.temperature, "offset": self.offset, **dict(self.fit)}

    @classmethod
    def of_manifest(cls, manifest: Mapping[str, Any]) -> Calibration:
        """A model manifest's calibration; the identity where it has none (an older model)."""
        block = manifest.get("calibration")
        if block is None:
            return cls()
        if not isinstance(block, Mapping):
            raise ValueError(f"calibration must be a JSON object, got {block!r}")
        fit = {k: v for k, v in block.items() if k not in ("temperature", "offset")}
        return cls(float(block["temperature"]), float(block["offset"]), fit)


def nll(s: NDArray[np.float64], gate: NDArray[np.float64], y: NDArray[np.bool_]) -> float:
    """Mean negative log-likelihood of the labels ``y`` (N,) under the deployed score
    ``gate x sigmoid(s)`` (s: (N,) calibrated logits; gate: (N,) in [0, 1]), each probability
    clipped to [1e-12, 1 - 1e-12]."""
    log_sig = -np.logaddexp(0.0, -s)  # log sigmoid(s), stable
    with np.errstate(divide="ignore"):
        log_p = np.log(gate) + log_sig
    p = np.exp(log_p)
    eps = 1e-12
    log_p = np.maximum(log_p, math.log(eps))
    log_q = np.log(np.clip(1.0 - p, eps, 1.0))
    return float(-np.mean(np.where(y, log_p, log_q)))


def prior_offset(success_rate: float) -> float:
    """The prior-shift correction: log odds of the training rows' success rate (clipped)."""
    pi = min(max(float(success_rate), PRIOR_CLIP), 1.0 - PRIOR_CLIP)
    return math.log(pi / (1.0 - pi))


def fit_temperature(z: ArrayLike, gate: ArrayLike, y: ArrayLike, *, offset: float = 0.0) -> float:
    """The temperature T minimising :func:`nll` of ``sigmoid(z / T + offset) x gate`` on the
    rows given: a bounded search over log T in :data:`T_BOUNDS` (float64, Brent's method, to
    1e-6 in log T). z, gate, y: (N,) logits, gates and labels; both classes must be present."""
    zz = np.asarray(z, dtype=np.float64)
    gg = np.asarray(gate, dtype=np.float64)
    yy = np.asarray(y, dtype=bool)
    if yy.all() or not yy.any():
        raise ValueError("fitting a temperature needs successes and failures among the rows")
    lo, hi = (math.log(t) for t in T_BOUNDS)
    res = minimize_scalar(
        lambda u: nll(zz * math.exp(-u) + offset, gg, yy),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-6},
    )
    return float(math.exp(res.x))


def calibrate(
    splits: Mapping[str, tuple[ArrayLike, ArrayLike, ArrayLike]],
    *,
    success_rate: float,
    prior_shift: bool = True,
    fit_on: str = "val",
    bins: int | None = None,
) -> Calibration:
    """Fit the calibration (module doc) on ``splits[fit_on]`` and report its ECE on every split.

    splits: name -> ``(z, gate, y)``, each (N,): network logits, gates, labels; success_rate:
    that of the training rows (the prior of the offset); prior_shift: False for the temperature
    alone (offset 0: the regression objective, module doc). Without ``fit_on`` rows of both classes
    the identity is returned, its ``fit`` saying why. ``fit["ece"][split]`` holds the ECE
    (``metrics.calibration_error``, ``bins`` equal-width bins: default ``metrics.ECE_BINS``) of
    the uncalibrated score, of temperature scaling alone (its own T, ``temperature_only``) and of
    the calibrated score.
    """
    from vamos_sim.affordance.metrics import ECE_BINS, calibration_error

    n_bins = ECE_BINS if bins is None else bins
    arrays = {
        k: (np.asarray(z, np.float64), np.asarray(g, np.float64), np.asarray(y, bool))
        for k, (z, g, y) in splits.items()
    }
    method = (
        "prior-shift offset, then temperature scaling (NLL on the validation split)"
        if prior_shift
        else "temperature scaling (NLL on the validation split)"
    )
    if fit_on not in arrays or len(np.unique(arrays[fit_on][2])) < 2:
        why = f"no {fit_on} rows of both classes to fit on: uncalibrated (T = 1, offset 0)"
        return Calibration(fit={"method": method, "fitted_on": None, "note": why})
    z, g, y = arrays[fit_on]
    offset = prior_offset(success_rate) if prior_shift else 0.0
    t = fit_temperature(z, g, y, offset=offset)
    t_only = fit_temperature(z, g, y)
    done = Calibration(t, offset)
    ece = {}
    for name, (zz, gg, yy) in arrays.items():
        if len(yy) == 0:
            continue

        def err(s: NDArray[np.float64], gg: NDArray[np.float64] = gg, yy: Any = yy) -> float:
            return calibration_error(yy, gg / (1.0 + np.exp(-s)), n_bins)

        ece[name] = {
            "uncalibrated": err(zz),
            "temperature_only": err(zz / t_only),
            "calibrated": err(done.logits(zz)),
        }
    return Calibration(
        t,
        offset,
        {
            "method": method,
            "fitted_on": fit_on,
            "train_success_rate": float(success_rate),
            "temperature_only": t_only,
            "ece_bins": n_bins,
            "ece": ece,
        },
    )
