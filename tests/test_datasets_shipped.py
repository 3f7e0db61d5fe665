"""The committed default data sets are of today's code, and the shipped models of those sets.

A data set names the code that made its rows (``data.rows.controller_identity`` and
``rows_code_hash``: syntax trees, docstrings dropped) and, for a learned controller, the
policy (``artifact_sha256``). A change of behaviour there makes these tests fail until the
sets are collected again (``datasets/README.md`` has the commands); a refactor that keeps
behaviour keeps the identities only where it leaves the code's syntax trees as they were, so
a refactor of that code is collected again too (its shards then come out byte-identical).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from vamos_sim.data.rows import controller_identity, rows_code_hash
from vamos_sim.robots import get_robot

DATASETS = Path(__file__).resolve().parents[1] / "datasets"
DEFAULTS = {"hound": "hound_mix", "spot": "spot_policy_mix"}


def _manifest(robot: str) -> dict:  # type: ignore[type-arg]
    path = DATASETS / DEFAULTS[robot] / "manifest.json"
    if not path.is_file():
        pytest.skip(f"no default {robot} data set committed")
    return json.loads(path.read_text())


@pytest.mark.parametrize("robot", sorted(DEFAULTS))
def test_the_default_data_set_is_of_todays_code(robot: str) -> None:
    settings = _manifest(robot)["settings"]
    spec = get_robot(robot)
    ident = controller_identity(spec)
    assert settings["controller"]["name"] == ident["name"]
    assert settings["controller"]["hash"] == ident["hash"], (
        f"{robot}'s controller code changed since datasets/{DEFAULTS[robot]} was collected: "
        "collect it again (datasets/README.md)"
    )
    assert settings["rows_code"] == rows_code_hash(), (
        "the code of rows (labels, starts, engine) changed since the data set was collected: "
        "collect it again (datasets/README.md)"
    )
    artifact = getattr(spec.make_controller, "artifact_sha256", "")
    assert settings["controller"].get("artifact_sha256", "") == artifact


@pytest.mark.parametrize("robot", sorted(DEFAULTS))
def test_the_shipped_model_is_of_the_default_data_set(robot: str) -> None:
    model_dir = get_robot(robot).affordance_model
    if model_dir is None or not (model_dir / "manifest.json").is_file():
        pytest.skip(f"no shipped {robot} model")
    model = json.loads((model_dir / "manifest.json").read_text())
    data = _manifest(robot)
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    assert model["data_manifest_sha256"] == hashlib.sha256(canonical.encode()).hexdigest()
    assert model["controller"]["controller"] == data["settings"]["controller"]
