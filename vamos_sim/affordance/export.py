"""ONNX exports of an affordance model, and running them with onnxruntime.

Two graphs:

- **Per query** (:func:`export_query_onnx`, ``model.onnx``): input ``inputs`` (N, 2 S) float32,
  the crop inputs of ``_crop.crop_inputs``; output ``logits`` (N,), the *calibrated* logits
  (``sigmoid(logits) x gate`` is the score). ``score(..., backend="onnx")`` runs it (torch and
  ONNX agree within 1e-5).
- **Deployment value map** (:func:`export_deploy_onnx`, ``deploy_21x21.onnx``): the form the
  released VAMOS deployment stack's value-map node loads (onnxruntime, first input, first
  output). Input ``heights`` (1, 21, 21) float32 metres, a robot-centred map on 0.25 m cells in
  the robot's frame: ``heights[0, r, c]`` is the height at ``x = (c - 10) * 0.25``,
  ``y = (r - 10) * 0.25`` metres (x forward, y left; row = y, column = x as in ``Terrain``; the
  robot at the centre cell (10, 10)); any vertical offset; NaN = unknown. Output ``affordance``
  (21, 21, 8) float32 in [0, 1]: ``out[r, c, b]`` is the affordance of the query at cell (r, c)
  heading ``b * 45`` degrees counter-clockwise from the robot's +x (the layout of the release's
  rough-terrain critic). It equals ``model.score`` on the same map (cell size 0.25 m, the map's
  corner as origin, the query at cell centre ``((c + 0.5) 0.25, (r + 0.5) 0.25)``) within float32
  rounding: the same arithmetic, with the first layer folded into one convolution kernel per
  heading (every cell reads its crop samples at the same offsets; ``_dense`` does the same with
  slices).

Both read the network through ``AffordanceModel.layers`` (``deployed_net``): the manifest's
calibration (temperature and offset) is folded into their last layer, as ``score`` and ``dense``
apply it.
"""

from __future__ import annotations

import io
import math
import os
import warnings
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import nn

from vamos_sim.affordance._crop import box_kernel, world_offsets
from vamos_sim.affordance._dense import HEADING_BINS
from vamos_sim.affordance._model import AffordanceModel
from vamos_sim.outputs import atomic_write

DEPLOY_SIZE = 21
"""Cells per side of the deployment stack's map."""
DEPLOY_CELL_M = 0.25
"""Cell size of the deployment stack's map, metres."""
OPSET = 17
"""ONNX opset of both exports."""


def onnx_session(model_bytes: bytes) -> Any:
    """An onnxruntime CPU session of a serialised ONNX model."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    return ort.InferenceSession(model_bytes, opts, providers=["CPUExecutionProvider"])


def _to_bytes(
    module: nn.Module, example: torch.Tensor, names: tuple[str, str], dynamic: bool
) -> bytes:
    buf = io.BytesIO()
    axes = {names[0]: {0: "n"}, names[1]: {0: "n"}} if dynamic else None
    with warnings.catch_warnings():
        # The TorchScript exporter (no onnxscript needed) and its notes on a graph it handles
        # fine: shape-inference remarks and its own deprecation notice.
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            module.eval(),
            (example,),
            cast(Any, buf),  # a file-like object works; the stub names paths only
            input_names=[names[0]],
            output_names=[names[1]],
            dynamic_axes=axes,
            opset_version=OPSET,
            dynamo=False,
        )
    return buf.getvalue()


def query_onnx_bytes(model: AffordanceModel) -> bytes:
    """The per-query network as ONNX bytes (input ``inputs`` (N, 2 S), output ``logits`` (N,),
    calibrated)."""
    example = torch.zeros((2, model.net.n_inputs), dtype=torch.float32)
    return _to_bytes(model.deployed_net(), example, ("inputs", "logits"), dynamic=True)


def export_query_onnx(model: AffordanceModel, path: str | os.PathLike[str]) -> Path:
    """Write :func:`query_onnx_bytes` to ``path`` (atomically)."""
    atomic_write(path, query_onnx_bytes(model))
    return Path(path)


def _folded_kernels(
    model: AffordanceModel, heading: float, cell: float
) -> tuple[NDArray[np.float32], NDArray[np.float32], tuple[int, int]]:
    """The first layer folded into convolution kernels for one heading on ``cell``-metre cells.

    Returns (k_rel (H + 1, kh, kw): the relative-height weights (divided by the height scale)
    and, last, the footprint indicator; k_known (H, kh, kw): the known-fraction weights;
    (tx0, ty0): the tap offset, in cells, of kernel element (0, 0) from the query's cell).
    """
    cfg = model.crop
    w1 = model.layers()[0][0].numpy().astype(np.float64)
    s_n = cfg.n_samples
    w_rel, w_known = w1[:, :s_n] / cfg.height_scale_m, w1[:, s_n:]
    off = world_offsets(cfg, np.array([heading]))[0] / cell  # (S, 2) cells
    base = np.floor(off).astype(int)
    frac = off - base
    tx0, ty0 = int(base[:, 0].min()), int(base[:, 1].min())
    kw, kh = int(base[:, 0].max()) - tx0 + 2, int(base[:, 1].max()) - ty0 + 2
    hidden = w1.shape[0]
    k_rel = np.zeros((hidden + 1, kh, kw))
    k_known = np.zeros((hidden, kh, kw))
    fp = cfg.footprint().astype(np.float64)
    for s in range(s_n):
        for dy, wy in ((0, 1.0 - frac[s, 1]), (1, frac[s, 1])):
            for dx, wx in ((0, 1.0 - frac[s, 0]), (1, frac[s, 0])):
                i, j = base[s, 1] - ty0 + dy, base[s, 0] - tx0 + dx
                k_rel[:hidden, i, j] += wy * wx * w_rel[:, s]
                k_rel[hidden, i, j] += wy * wx * fp[s]
                k_known[:, i, j] += wy * wx * w_known[:, s]
    return k_rel.astype(np.float32), k_known.astype(np.float32), (tx0, ty0)


class DeployGraph(nn.Module):
    """(1, n, n) heights (NaN = unknown) -> (n, n, H) affordance; see the module docstring."""

    box: torch.Tensor

    def __init__(
        self, model: AffordanceModel, *, size: int, cell: float, headings: NDArray[np.float64]
    ) -> None:
        super().__init__()
        cfg = model.crop
        lin = model.deployed_net().linears()  # calibrated
        self.size, self.hidden = size, lin[0].weight.shape[0]
        self.known_min, self.known_span = cfg.known_min, cfg.known_full - cfg.known_min
        self.n_fp = float(cfg.footprint().sum())
        folded = [_folded_kernels(model, float(a), cell) for a in headings]
        self.pad = max(max(abs(t[2][0]), abs(t[2][1]), *t[0].shape[1:]) for t in folded) + 1
        self.taps = [t[2] for t in folded]
        for k, (k_rel, k_known, _) in enumerate(folded):
            self.register_buffer(f"k_rel{k}", torch.from_numpy(k_rel)[:, None])
            self.register_buffer(f"k_known{k}", torch.from_numpy(k_known)[:, None])
        box = (box_kernel(cell, cfg.resolution_m) if cfg.box_filter else np.ones(1)).astype(
            np.float32
        )
        self.register_buffer("box", torch.from_numpy(box))
        self.k_box = len(box)
        self.pad += len(box) // 2
        self.b1 = nn.Parameter(lin[0].bias.detach().clone(), requires_grad=False)
        self.rest = nn.ModuleList([copy_linear(m) for m in lin[1:]])

    def forward(self, heights: torch.Tensor) -> torch.Tensor:
        """heights (1, n, n) -> (n, n, H)."""
        known = ~torch.isnan(heights)
        h0 = torch.where(known, heights, torch.zeros_like(heights))
        m = known.to(torch.float32)
        both = F.pad(torch.stack([h0, m]), [self.pad] * 4)  # (2, 1, n + 2p, n + 2p)
        k = self.k_box
        if k > 1:  # the box filter of _crop.prepare_map, separable
            both = F.conv2d(both, self.box.reshape(1, 1, k, 1), padding=(k // 2, 0))
            both = F.conv2d(both, self.box.reshape(1, 1, 1, k), padding=(0, k // 2))
        n, p, hid = self.size, self.pad, self.hidden
        bh_here, bm_here = both[0, 0, p : p + n, p : p + n], both[1, 0, p : p + n, p : p + n]
        here_known = bm_here > 1e-6
        z_here = torch.where(
            here_known, bh_here / bm_here.clamp_min(1e-6), torch.zeros_like(bh_here)
        )
        outs = []
        for k, (tx0, ty0) in enumerate(self.taps):
            k_rel, k_known = getattr(self, f"k_rel{k}"), getattr(self, f"k_known{k}")
            kh, kw = k_rel.shape[-2:]
            win = both[:, :, p + ty0 : p + ty0 + n + kh - 1, p + tx0 : p + tx0 + n + kw - 1]
            a = F.conv2d(win, k_rel)  # (2, H + 1, n, n): [h0, m] x [rel kernels, footprint]
            a_m = F.conv2d(win[1:], k_known)[0]  # (H, n, n)
            fh, fm = a[0, hid], a[1, hid]
            z_fp = torch.where(fm > 1e-6, fh / fm.clamp_min(1e-6), torch.zeros_like(fh))
            z0 = torch.where(here_known, z_here, z_fp)
            x = torch.relu(a[0, :hid] - z0[None] * a[1, :hid] + a_m + self.b1[:, None, None])
            x = x.reshape(hid, n * n).transpose(0, 1)
            for i, lin in enumerate(self.rest):
                x = lin(x)
                if i < len(self.rest) - 1:
                    x = torch.relu(x)
            g = ((fm / self.n_fp - self.known_min) / self.known_span).clamp(0.0, 1.0)
            outs.append(torch.sigmoid(x[:, 0]).reshape(n, n) * g)
        return torch.stack(outs, dim=-1)


def copy_linear(lin: nn.Linear) -> nn.Linear:
    """A detached copy of a linear layer."""
    out = nn.Linear(lin.in_features, lin.out_features)
    with torch.no_grad():
        out.weight.copy_(lin.weight)
        out.bias.copy_(lin.bias)
    return out.requires_grad_(False)


def deploy_onnx_bytes(
    model: AffordanceModel, *, size: int = DEPLOY_SIZE, cell: float = DEPLOY_CELL_M
) -> bytes:
    """The deployment value-map graph as ONNX bytes (module docstring)."""
    if size < 2 or not (math.isfinite(cell) and cell > 0):
        raise ValueError(f"deploy map needs size >= 2 cells and cell > 0 m, got {size}, {cell}.")
    graph = DeployGraph(model, size=size, cell=cell, headings=HEADING_BINS)
    example = torch.zeros((1, size, size), dtype=torch.float32)
    return _to_bytes(graph, example, ("heights", "affordance"), dynamic=False)


def export_deploy_onnx(
    model: AffordanceModel,
    path: str | os.PathLike[str],
    *,
    size: int = DEPLOY_SIZE,
    cell: float = DEPLOY_CELL_M,
) -> Path:
    """Write :func:`deploy_onnx_bytes` to ``path`` (atomically)."""
    atomic_write(path, deploy_onnx_bytes(model, size=size, cell=cell))
    return Path(path)


def run_deploy(session: Any, heights: NDArray[np.float32]) -> NDArray[np.float32]:
    """Run a deployment graph the way the value-map node does: first input, first output."""
    name = session.get_inputs()[0].name
    out: NDArray[np.float32] = session.run(None, {name: heights.astype(np.float32)})[0]
    return out
