"""The affordance MLP: crop inputs (N, 2 S) -> one logit per query."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn


class AffordanceNet(nn.Module):
    """ReLU MLP ``2 S -> hidden... -> 1``; ``forward`` returns logits (N,).

    Input layout (``_crop.crop_inputs``): S relative heights then S known fractions, each
    forward-major over the crop's F x L samples.
    """

    def __init__(self, n_inputs: int, hidden: Sequence[int]) -> None:
        super().__init__()
        dims = [int(n_inputs), *(int(h) for h in hidden)]
        layers: list[nn.Module] = []
        for a, b in itertools.pairwise(dims):
            layers += [nn.Linear(a, b), nn.ReLU()]
        layers.append(nn.Linear(dims[-1], 1))
        self.layers = nn.Sequential(*layers)
        self.n_inputs = int(n_inputs)
        self.hidden = tuple(int(h) for h in hidden)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (N, 2 S) float32 -> (N,) logits."""
        out: torch.Tensor = self.layers(x).squeeze(-1)
        return out

    def linears(self) -> list[nn.Linear]:
        """The linear layers, first to last."""
        return [m for m in self.layers if isinstance(m, nn.Linear)]

    def to_arrays(self) -> dict[str, NDArray[np.float32]]:
        """Weights as plain arrays ``w0, b0, w1, b1, ...`` (for ``weights.npz``)."""
        out: dict[str, NDArray[np.float32]] = {}
        for i, lin in enumerate(self.linears()):
            out[f"w{i}"] = lin.weight.detach().cpu().numpy().astype(np.float32)
            out[f"b{i}"] = lin.bias.detach().cpu().numpy().astype(np.float32)
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, NDArray[np.float32]]) -> AffordanceNet:
        """Inverse of :meth:`to_arrays`; shapes define the architecture."""
        n = len([k for k in arrays if k.startswith("w")])
        if n < 1 or any(f"w{i}" not in arrays or f"b{i}" not in arrays for i in range(n)):
            raise ValueError(
                f"weights must hold w0, b0, ..., w{n - 1}, b{n - 1}; got {sorted(arrays)}."
            )
        ws = [np.asarray(arrays[f"w{i}"]) for i in range(n)]
        net = cls(ws[0].shape[1], [w.shape[0] for w in ws[:-1]])
        with torch.no_grad():
            for i, lin in enumerate(net.linears()):
                if tuple(lin.weight.shape) != ws[i].shape:
                    raise ValueError(
                        f"weights w{i} has shape {ws[i].shape}, expected {tuple(lin.weight.shape)}."
                    )
                lin.weight.copy_(torch.from_numpy(ws[i]))
                lin.bias.copy_(torch.from_numpy(np.asarray(arrays[f"b{i}"])))
        return net.eval()
