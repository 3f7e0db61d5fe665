"""Difference features: a fixed linear map of the crop inputs used while training, then folded.

The MLP is trained on the crop inputs plus differences of relative heights (step edges, the
features the labels hinge on); the map being linear, :meth:`_DiffNet.fold` turns the trained
network into the plain :class:`AffordanceNet` on the crop inputs that ships.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from vamos_sim.affordance._crop import CropConfig
from vamos_sim.affordance._net import AffordanceNet


def difference_transform(
    crop: CropConfig, gain: float = 2.0, forward_lags: tuple[int, ...] = (1, 2)
) -> torch.Tensor:
    """(n_features, 2 S): the crop inputs, then ``gain`` x the differences of relative heights
    ``lag`` samples apart along the heading (each of ``forward_lags``) and of neighbours across
    it. Lag 2 holds a whole riser in one difference wherever it falls between samples (lag 1
    splits one that falls on a sample into two halves)."""
    f, lat, s = crop.n_forward, crop.n_lateral, crop.n_samples
    idx = np.arange(s).reshape(f, lat)
    pairs = [(idx[k:], idx[:-k]) for k in forward_lags] + [(idx[:, 1:], idx[:, :-1])]
    n_diff = sum(a.size for a, _ in pairs)
    t = np.zeros((2 * s + n_diff, 2 * s), dtype=np.float32)
    t[np.arange(2 * s), np.arange(2 * s)] = 1.0
    row = 2 * s
    for a, b in pairs:
        for i, j in zip(a.ravel(), b.ravel(), strict=True):
            t[row, i], t[row, j] = gain, -gain
            row += 1
    return torch.from_numpy(t)


class _DiffNet(nn.Module):
    """Training-time network: a fixed linear feature map (:func:`difference_transform`), then
    the MLP. Being linear, the map folds into the first layer (:meth:`fold`): the shipped model
    is a plain :class:`AffordanceNet` on the crop inputs. Differences of neighbouring heights
    are the step edges the labels hinge on; given to the optimiser directly they are better
    conditioned than as small differences of large relative heights (mounds span metres)."""

    transform: torch.Tensor

    def __init__(
        self, crop: CropConfig, hidden: tuple[int, ...], forward_lags: tuple[int, ...] = (1, 2)
    ) -> None:
        super().__init__()
        self.register_buffer("transform", difference_transform(crop, forward_lags=forward_lags))
        self.inner = AffordanceNet(self.transform.shape[0], hidden)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.inner(x @ self.transform.T)
        return out

    def fold(self) -> AffordanceNet:
        """The equivalent plain network on the crop inputs."""
        arrays = self.inner.to_arrays()
        arrays["w0"] = (torch.from_numpy(arrays["w0"]) @ self.transform).numpy()
        return AffordanceNet.from_arrays(arrays)
