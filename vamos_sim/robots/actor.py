"""The learned policy's actor as plain arrays, and the network built from them in code.

A shipped policy's weights are a ``.npz`` of float32 arrays (read with ``allow_pickle=False``:
loading a policy someone gave you runs none of their code), laid out as ``network`` in its
manifest says:

    obs_mean, obs_std          (D,)        the observation normaliser: (obs - mean) / (std + eps)
    layer{i}.weight            (out, in)   Linear layers, ELU between them, none after the last
    layer{i}.bias              (out,)

``weights_sha256`` hashes the arrays' names, dtypes, shapes and contents, not the file's bytes,
so the same weights in another container (or written by another numpy) keep their identity.
``MLPActor`` is the network; torch is imported only when one is built.
"""

from __future__ import annotations

import hashlib
import itertools
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: ``network.kind`` of the one architecture this code builds.
NETWORK_KIND = "normalised mlp"
#: Activations ``MLPActor`` knows (between layers; the output is linear).
ACTIVATIONS = ("elu",)


def weights_sha256(arrays: dict[str, NDArray[Any]]) -> str:
    """sha256 over the arrays in name order: name, dtype, shape, C-order bytes."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def array_names(layers: list[int]) -> list[str]:
    """The arrays a network of ``layers`` sizes (input first) holds."""
    names = ["obs_mean", "obs_std"]
    for i in range(len(layers) - 1):
        names += [f"layer{i}.weight", f"layer{i}.bias"]
    return names


def check_network(source: object, network: dict[str, Any]) -> list[int]:
    """The layer sizes of a manifest's ``network`` block, refused (``ValueError`` naming
    ``source``) where this code cannot build it."""
    layers = network.get("layers")
    if (
        network.get("kind") != NETWORK_KIND
        or network.get("activation") not in ACTIVATIONS
        or not isinstance(layers, list)
        or len(layers) < 2
        or not all(isinstance(n, int) and n > 0 for n in layers)
        or not isinstance(network.get("normalizer_eps"), (int, float))
    ):
        raise ValueError(
            f"{source}: network {network!r} is not one this code builds (kind {NETWORK_KIND!r}, "
            f"activation one of {ACTIVATIONS}, layers a list of sizes, normalizer_eps a number)."
        )
    return [int(n) for n in layers]


def read_weights(path: Path, network: dict[str, Any], sha256: str) -> dict[str, NDArray[Any]]:
    """The arrays of ``path``, checked against the manifest: names and shapes as ``network``
    says, float32, and contents whose ``weights_sha256`` is ``sha256``. Any mismatch (or a file
    that is not a plain ``.npz``: pickled objects are refused) is a ``ValueError`` naming it."""
    layers = check_network(path, network)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as e:
        raise ValueError(
            f"{path} is not a policy's weights (a .npz of plain arrays): {e}. Export it again "
            "with scripts/train_policy_export.py."
        ) from None
    want: dict[str, tuple[int, ...]] = {"obs_mean": (layers[0],), "obs_std": (layers[0],)}
    for i, (n_in, n_out) in enumerate(itertools.pairwise(layers)):
        want[f"layer{i}.weight"] = (n_out, n_in)
        want[f"layer{i}.bias"] = (n_out,)
    got = {k: tuple(v.shape) for k, v in arrays.items()}
    if got != want or any(v.dtype != np.float32 for v in arrays.values()):
        raise ValueError(
            f"{path} holds arrays {got} ({sorted({str(v.dtype) for v in arrays.values()})}); "
            f"its manifest's network needs {want}, float32."
        )
    actual = weights_sha256(arrays)
    if actual != sha256:
        raise ValueError(
            f"{path}: its weights hash to {actual[:12]}..., the manifest names "
            f"{sha256[:12]}...: the file was changed or belongs to another policy."
        )
    return arrays


def build_actor(arrays: dict[str, NDArray[Any]], network: dict[str, Any]) -> Any:
    """The torch module (``MLPActor``) of checked arrays: (N, D) float32 -> (N, A) float32."""
    import torch

    layers = check_network("network", network)
    eps = float(network["normalizer_eps"])

    class MLPActor(torch.nn.Module):
        """(obs - mean) / (std + eps), then Linear + ELU, ..., Linear (rsl-rl's MLP actor)."""

        def __init__(self) -> None:
            super().__init__()
            self.obs_mean: torch.Tensor
            self.obs_std: torch.Tensor
            self.register_buffer("obs_mean", torch.from_numpy(arrays["obs_mean"].copy()))
            self.register_buffer("obs_std", torch.from_numpy(arrays["obs_std"].copy()))
            self.linears = torch.nn.ModuleList()
            for i, (n_in, n_out) in enumerate(itertools.pairwise(layers)):
                lin = torch.nn.Linear(n_in, n_out)
                with torch.no_grad():
                    lin.weight.copy_(torch.from_numpy(arrays[f"layer{i}.weight"]))
                    lin.bias.copy_(torch.from_numpy(arrays[f"layer{i}.bias"]))
                self.linears.append(lin)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            x = torch.div(torch.sub(x, self.obs_mean), torch.add(self.obs_std, eps))
            last = len(self.linears) - 1
            for i, lin in enumerate(self.linears):
                # Linear.forward's own call, without a module call per layer (the policy runs
                # every other control step).
                assert isinstance(lin, torch.nn.Linear)
                x = torch.nn.functional.linear(x, lin.weight, lin.bias)
                if i < last:
                    x = torch.nn.functional.elu(x)
            return x

    actor = MLPActor()
    actor.eval()
    actor.requires_grad_(False)
    return actor
