"""Files a user may have been given are read without running anything in them.

Each loader gets a file whose pickle, if unpickled, would create ``marker``: it must refuse the
file with a clear error and the marker must not exist afterwards. Also: the shipped policy's
weights are checked against its manifest, and its identity is its arrays' contents, not the
file's bytes.
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from vamos_sim.robots.actor import array_names, weights_sha256
from vamos_sim.robots.learned import (
    load_actor,
    policy_dir,
    policy_identity,
    read_policy_manifest,
)


class _Payload:
    """Unpickling this opens (creates) the marker file: proof that code ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str, str]]:
        return (open, (str(self.marker), "w"))


def _crafted_npz(path: Path, names: list[str], marker: Path) -> None:
    """An .npz whose every member is an object array holding the payload (a pickle)."""
    members = {n: np.array([_Payload(marker)], dtype=object) for n in names}
    buf = io.BytesIO()
    np.savez(buf, **members)  # type: ignore[arg-type]
    path.write_bytes(buf.getvalue())


@pytest.fixture
def marker(tmp_path: Path) -> Path:
    m = tmp_path / "code_ran"
    # The payload works: unpickling it does create the marker.
    import pickle

    pickle.loads(pickle.dumps(_Payload(m))).close()
    assert m.exists()
    m.unlink()
    return m


def test_a_pickled_checkpoint_is_refused_without_running(tmp_path: Path, marker: Path) -> None:
    from vamos_sim.locomotion.train import load_checkpoint

    path = tmp_path / "checkpoint.pt"
    torch.save({"format": "vamos-sim/locomotion-checkpoint", "x": _Payload(marker)}, path)
    with pytest.raises(ValueError, match="read without running code"):
        load_checkpoint(path)
    assert not marker.exists()


def _policy_copy(tmp_path: Path) -> Path:
    src = policy_dir()
    if not (src / "manifest.json").is_file():
        pytest.skip("no shipped Spot policy")
    d = tmp_path / "policy"
    shutil.copytree(src, d, ignore=shutil.ignore_patterns("train_state"))
    return d


def test_a_policy_with_pickled_weights_is_refused_without_running(
    tmp_path: Path, marker: Path
) -> None:
    d = _policy_copy(tmp_path)
    man = read_policy_manifest(d)
    names = array_names(man["network"]["layers"])
    _crafted_npz(d / man["policy_file"], names, marker)
    with pytest.raises(ValueError, match="not a policy's weights"):
        load_actor(d)
    assert not marker.exists()


def test_a_format_1_policy_is_refused_by_name(tmp_path: Path) -> None:
    d = _policy_copy(tmp_path)
    man = json.loads((d / "manifest.json").read_text())
    (d / "manifest.json").write_text(json.dumps(man | {"format_version": 1}))
    with pytest.raises(ValueError, match="TorchScript archive, which runs code"):
        read_policy_manifest(d)


def test_policy_weights_are_checked_and_named_by_their_contents(tmp_path: Path) -> None:
    d = _policy_copy(tmp_path)
    _, man = load_actor(d)
    with np.load(d / man["policy_file"], allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    assert weights_sha256(arrays) == man["weights_sha256"]
    # The same arrays in another container (uncompressed, other member order) load as they are.
    np.savez(d / man["policy_file"], **dict(reversed(list(arrays.items()))))  # type: ignore[arg-type]
    load_actor(d)
    # One weight changed: refused, naming both hashes.
    arrays["layer0.bias"] = arrays["layer0.bias"] + np.float32(1e-3)
    np.savez(d / man["policy_file"], **arrays)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="the file was changed or belongs to another policy"):
        load_actor(d)
    # The identity names what decides the walk: the action block is in it, the prose is not.
    assert policy_identity(man | {"training_command": "other"}) == policy_identity(man)
    act = man["action"]
    assert policy_identity(man | {"action": act | {"kind": "reworded"}}) == policy_identity(man)
    for key, value in (("stand_with_trot", not act["stand_with_trot"]), ("clip", 9.0)):
        assert policy_identity(man | {"action": act | {key: value}}) != policy_identity(man)


def test_a_pickled_scenario_heights_file_is_refused_without_running(
    tmp_path: Path, marker: Path
) -> None:
    from vamos_sim.nav.scenario_file import read_scenario, write_scenario
    from vamos_sim.nav.scenarios import get_scenario

    out, npy = write_scenario(get_scenario("course-mounds", 0), tmp_path / "s.json")
    np.save(npy, np.array([_Payload(marker)], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="pickles are never loaded"):
        read_scenario(out)
    assert not marker.exists()


def test_a_pickled_data_set_shard_is_refused_without_running(tmp_path: Path, marker: Path) -> None:
    from vamos_sim.data.dataset import COLUMNS, read_shard

    path = tmp_path / "shard_00000.npz"
    _crafted_npz(path, [*COLUMNS, "cause_code", "meta"], marker)
    with pytest.raises(ValueError, match="allow_pickle"):
        read_shard(path)
    assert not marker.exists()


def test_a_pickled_terrain_shard_is_refused_without_running(tmp_path: Path, marker: Path) -> None:
    from vamos_sim.terrain._shards import read_shard

    path = tmp_path / "shard_00000.npz"
    _crafted_npz(path, ["meta", "heights_00000"], marker)
    with pytest.raises(ValueError, match="allow_pickle"):
        read_shard(path)
    assert not marker.exists()


def test_a_pickled_affordance_model_is_refused_without_running(
    tmp_path: Path, marker: Path
) -> None:
    from vamos_sim.affordance import load
    from vamos_sim.affordance._model import resolve
    from vamos_sim.outputs import OutputError

    src = resolve("hound")
    d = tmp_path / "model"
    shutil.copytree(src, d)
    with np.load(src / "weights.npz", allow_pickle=False) as z:
        names = list(z.files)
    _crafted_npz(d / "weights.npz", names, marker)
    with pytest.raises(OutputError, match="cannot read the model"):
        load(d)
    assert not marker.exists()


def test_a_pickled_trajectory_shard_is_refused_without_running(
    tmp_path: Path, marker: Path
) -> None:
    from vamos_sim.planner.vlm_data import _load_shard
    from vamos_sim.terrain import Terrain

    path = tmp_path / "traj_00000.npz"
    _crafted_npz(path, ["format", "kind", "seed", "lengths", "times", "poses"], marker)
    flat = Terrain(np.zeros((8, 8), dtype=np.float32), 0.1)
    with pytest.raises(ValueError, match="not a readable trajectory shard"):
        _load_shard(path, flat, 0)
    assert not marker.exists()
