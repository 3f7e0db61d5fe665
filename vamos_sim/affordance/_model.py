"""The deployable affordance model: ``load(name_or_path)`` and ``model.score(...)``.

A model directory holds ``manifest.json`` (format ``"vamos-sim affordance model"``, version 1:
the robot, the crop geometry, the architecture, how it was trained and its test metrics) and
``weights.npz`` (the MLP's arrays ``w0, b0, w1, b1, ...``, as trained); ``model.onnx`` (per-query
network) and ``deploy_21x21.onnx`` (the deployment stack's value-map graph, ``export.py``) sit
beside them when exported.

The deployed score is ``sigmoid(logit / T + offset) x gate``: the manifest's ``calibration``
(``_calibration.py``: the temperature T fitted on the validation split, the offset the
class-balanced batches' prior shift). :meth:`AffordanceModel.layers` is the one place that applies
it (folded into the last layer's weight and bias); ``score`` (torch and ONNX), ``dense`` and both
ONNX exports read the network through it, so they agree. A manifest without ``calibration`` (a
model trained before it existed) loads as T = 1, offset 0: the scores it gave before.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import ArrayLike, NDArray

from vamos_sim._resources import resource
from vamos_sim.affordance._calibration import Calibration
from vamos_sim.affordance._crop import (
    CropConfig,
    check_map,
    check_queries,
    crop_inputs,
    prepare_map,
)
from vamos_sim.affordance._net import AffordanceNet
from vamos_sim.outputs import (
    OutputError,
    atomic_path,
    check_manifest,
    file_sha256,
    read_manifest,
    write_manifest,
)
from vamos_sim.robots import get_robot, robots

log = logging.getLogger(__name__)

FORMAT = "vamos-sim affordance model"
"""The ``format`` of a model directory's manifest."""
FORMAT_VERSION = 1
"""The layout version this code reads and writes."""
WEIGHTS = "weights.npz"
"""The weights' file name inside a model directory."""
POLICIES = resource("policies", must_exist=False)
"""Where the built-in robots' models ship: the package's ``policies/`` (the repository's, linked).
Which model belongs to which robot is the robot's ``RobotSpec.affordance_model``."""

Backend = Literal["torch", "onnx"]


class AffordanceModel:
    """F(M, x, y, a) -> [0, 1] for one robot: the probability that its controller traverses a
    query, from the local elevation map around it (crop geometry: :class:`CropConfig`)."""

    def __init__(
        self,
        net: AffordanceNet,
        crop: CropConfig,
        *,
        robot: str,
        objective: Literal["classification", "regression"] = "classification",
        manifest: Mapping[str, Any] | None = None,
        calibration: Calibration | None = None,
    ) -> None:
        if net.n_inputs != 2 * crop.n_samples:
            raise ValueError(
                f"network takes {net.n_inputs} inputs but the crop has 2 x {crop.n_samples}; "
                "the weights and the crop geometry come from different models."
            )
        self.net = net.eval()
        self.crop = crop
        self.robot = robot
        self.objective = objective
        self.manifest: dict[str, Any] = dict(manifest or {})
        self.calibration = calibration or Calibration()
        """How logits become probabilities (module doc); the identity for an uncalibrated one."""
        self._onnx: Any = None

    def layers(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """The network as deployed: each linear layer's (weight (out, in), bias (out,)), detached,
        ReLU between them; the last one's (1, hidden) weight and (1,) bias are the trained ones
        divided by the temperature, plus the offset to the bias (``Calibration``), so that its
        output is the calibrated logit. The one place calibration is applied (module doc); for an
        uncalibrated model, the trained tensors themselves."""
        out = [(m.weight.detach(), m.bias.detach()) for m in self.net.linears()]
        cal = self.calibration
        if not cal.identity:
            w, b = out[-1]
            out[-1] = (w / cal.temperature, b / cal.temperature + cal.offset)
        return out

    def deployed_net(self) -> AffordanceNet:
        """A copy of the network with :meth:`layers`' weights (what the ONNX exports hold)."""
        arrays = {}
        for i, (w, b) in enumerate(self.layers()):
            arrays[f"w{i}"], arrays[f"b{i}"] = w.numpy(), b.numpy()
        return AffordanceNet.from_arrays(arrays)

    def score(
        self,
        heights: ArrayLike,
        cell_size: float,
        points: ArrayLike,
        headings: ArrayLike,
        *,
        backend: Backend = "torch",
    ) -> NDArray[np.float64]:
        """Affordance of N queries on one elevation map.

        heights: (rows, cols) float metres, row = y, column = x, origin at the corner of cell
        (0, 0) (the :class:`~vamos_sim.terrain.Terrain` convention); NaN = unknown (module doc of
        ``_crop``). cell_size: metres (> 0; any: the map is resampled to the model's resolution).
        points: (N, 2) metres, map frame, inside the map. headings: (N,) radians, direction of
        travel, 0 = +x, counter-clockwise. backend: ``"torch"`` or ``"onnx"`` (onnxruntime; the
        same numbers within 1e-5). Returns (N,) float64 in [0, 1], 1 = traversable.
        """
        h, cs = check_map(heights, cell_size)
        p, a = check_queries(h.shape, cs, points, headings)
        if len(p) == 0:
            return np.zeros(0)
        with _threads_for(len(p)):
            x, g = crop_inputs(self.crop, prepare_map(self.crop, h, cs), cs, p, a)
            return self._probabilities(x, backend) * g

    def _probabilities(self, x: NDArray[np.float32], backend: Backend) -> NDArray[np.float64]:
        if backend == "torch":
            with torch.no_grad(), _threads_for(len(x)):
                z = _forward(self.layers(), torch.from_numpy(x)).numpy()
        elif backend == "onnx":
            z = self.onnx_session().run(None, {"inputs": x})[0].reshape(-1)
        else:
            raise ValueError(f"backend must be 'torch' or 'onnx', got {backend!r}.")
        return np.asarray(1.0 / (1.0 + np.exp(-z.astype(np.float64))))

    def onnx_session(self) -> Any:
        """An onnxruntime session of the per-query network (exported in memory, then cached:
        the weights and calibration of its first call)."""
        if self._onnx is None:
            from vamos_sim.affordance.export import onnx_session, query_onnx_bytes

            self._onnx = onnx_session(query_onnx_bytes(self))
        return self._onnx

    def dense(
        self, heights: ArrayLike, cell_size: float, headings: ArrayLike | None = None
    ) -> NDArray[np.float32]:
        """Affordance at every cell centre for each heading: (H, rows, cols) float32.

        headings: (H,) radians (default the 8 bins ``b * 45 deg``). Equals :meth:`score` at
        the cell centres (within float32 rounding) at a fraction of its cost: one batched
        pass, the headings on ``torch.get_num_threads()`` worker threads (``_dense.py``).
        """
        from vamos_sim.affordance._dense import dense_map

        return dense_map(self, heights, cell_size, headings)

    def save(self, path: str | os.PathLike[str], **fields: Any) -> Path:
        """Write ``weights.npz`` and ``manifest.json`` (``fields`` merged into the manifest)."""
        out = Path(path)
        out.mkdir(parents=True, exist_ok=True)
        with atomic_path(out / WEIGHTS) as tmp, open(tmp, "wb") as f:
            savez: Any = np.savez  # numpy's stub types **kwds as its own options
            savez(f, **self.net.to_arrays())
        doc = {**self.manifest, **fields, **self.describe()}
        for k in ("format", "format_version"):
            doc.pop(k, None)
        self.manifest = write_manifest(out, FORMAT, FORMAT_VERSION, **doc)
        return out

    def describe(self) -> dict[str, Any]:
        """The manifest fields that define the model (robot, objective, crop, architecture)."""
        return {
            "robot": self.robot,
            "objective": self.objective,
            "crop": self.crop.to_dict(),
            "hidden": list(self.net.hidden),
            "inputs": "rel (S) then known (S), forward-major over F x L samples",
            "calibration": self.calibration.to_dict(),
        }


def _forward(layers: list[tuple[torch.Tensor, torch.Tensor]], x: torch.Tensor) -> torch.Tensor:
    """(N, 2 S) inputs -> (N,) logits through ``AffordanceModel.layers`` (ReLU between)."""
    for i, (w, b) in enumerate(layers):
        x = F.linear(x, w, b)
        if i < len(layers) - 1:
            x = torch.relu(x)
    return x.squeeze(-1)


SMALL_BATCH = 8192
"""Batches up to this many queries run the MLP on one torch thread (see :func:`_threads_for`)."""


@contextlib.contextmanager
def _threads_for(n: int) -> Iterator[None]:
    """One torch thread for a small batch, then the caller's setting back.

    A few thousand queries are well under a millisecond of MLP on one core; a second thread can
    only add its wake-up latency, which on a busy machine is the whole cost (measured: 250
    queries 3.3 ms on one thread, 24 ms on two, load average 5 on 2 cores).
    """
    before = torch.get_num_threads()
    if n > SMALL_BATCH or before == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def resolve(name_or_path: str | os.PathLike[str]) -> Path:
    """A registered robot's name -> the directory of the model it ships
    (``RobotSpec.affordance_model``); anything else is a path."""
    s = os.fspath(name_or_path)
    if s in robots():
        shipped = get_robot(s).affordance_model
        if shipped is None:
            raise FileNotFoundError(
                f"robot {s!r} ships no affordance model; train one with `vamos-sim "
                f"train-affordance --robot {s} --data DIR --out DIR` and give that directory."
            )
        return Path(shipped)
    return Path(s)


def weights_sha256(name_or_path: str | os.PathLike[str]) -> str | None:
    """sha256 of the weights :func:`load` would read for ``name_or_path`` (what identifies a
    result computed with that model), or None where there is no model."""
    try:
        weights = resolve(name_or_path) / WEIGHTS
    except FileNotFoundError:  # a robot that ships no model
        return None
    return file_sha256(weights) if weights.is_file() else None


def load(name_or_path: str | os.PathLike[str], *, robot: str | None = None) -> AffordanceModel:
    """Load a model: a registered robot's name (the model it ships, ``RobotSpec.
    affordance_model``: ``"hound"``'s in ``policies/``) or a model directory. robot: if given,
    the model must describe that robot. Errors name the problem (a
    missing model, another format or version, another robot, damaged weights)."""
    path = resolve(name_or_path)
    if not path.is_dir():
        if os.fspath(name_or_path) in robots():  # a robot whose shipped model is not there
            cmd = f"vamos-sim train-affordance --robot {name_or_path} --data DIR --out DIR"
            raise FileNotFoundError(
                f"no affordance model at {str(path)!r}; train one with `{cmd}`."
            )
        what = "is a file, not a model directory" if path.exists() else "does not exist"
        cmd = f"vamos-sim train-affordance --robot {robot or 'R'} --data DIR --out DIR"
        raise FileNotFoundError(
            f"no affordance model at {str(path)!r}: it {what}, and it is not a registered robot "
            f"({', '.join(robots())}); give a robot's name or the --out directory of `{cmd}`."
        )
    manifest = read_manifest(path)
    if manifest is None:
        raise OutputError(f"{str(path)!r} has no readable manifest.json; it is not a {FORMAT}.")
    check_manifest(manifest, FORMAT, FORMAT_VERSION, where=repr(str(path)))
    if not manifest.get("complete", True):
        raise OutputError(f"{str(path)!r} holds an unfinished model (training did not complete).")
    if robot is not None and manifest.get("robot") != robot:
        raise OutputError(
            f"{str(path)!r} is the affordance model of robot {manifest.get('robot')!r}, not "
            f"{robot!r}; load the {robot!r} model instead."
        )
    try:
        with np.load(path / WEIGHTS, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        net = AffordanceNet.from_arrays(arrays)
        crop = CropConfig(**manifest["crop"])
        calibration = Calibration.of_manifest(manifest)
    except (OSError, KeyError, ValueError, TypeError) as e:
        raise OutputError(f"{str(path)!r}: cannot read the model ({e}).") from e
    return AffordanceModel(
        net,
        crop,
        robot=str(manifest["robot"]),
        objective=manifest.get("objective", "classification"),
        manifest=manifest,
        calibration=calibration,
    )
