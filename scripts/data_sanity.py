"""The sanity users read first, from two robots' data sets over the same terrain set.

    .venv/bin/python scripts/data_sanity.py out/spot_paper1000 out/hound_paper1000

Prints, per data set, the success rate (over labelled rows) of three groups of rows, classified
from the terrain along each rollout's straight path (start + heading x 3 m, sampled every 5 cm,
the robot's half width either side):

- ``stairs``: rows on the ``stairs`` kind whose path crosses at least one riser (a height step of
  0.04-0.2 m between neighbouring samples): Spot should be above Hound;
- ``flat``: rows on any kind whose path has a height range under 3 cm: both should be high;
- ``tall box``: rows whose path meets a vertical face of more than 0.3 m (up, between two
  samples 5 cm apart) within 2 m of the start: both should fail (neither passes a tall wall).

Then the stairs rows split by direction (up, down, along a level), where the two robots differ.
"""

from __future__ import annotations

import argparse

import numpy as np

from vamos_sim.data import load_dataset
from vamos_sim.data.dataset import Dataset


def path_profiles(ds: Dataset, length_m: float = 3.0, step_m: float = 0.05) -> np.ndarray:
    """(N, S) terrain heights along each row's straight path (centre line), metres."""
    c = ds.columns
    s = np.arange(0.0, length_m + 1e-9, step_m)
    out = np.full((len(ds), len(s)), np.nan)
    for i in np.unique(c["terrain_index"]):
        rows = np.flatnonzero(c["terrain_index"] == i)
        t = ds.terrain(int(i))
        d = np.column_stack([np.cos(c["heading"][rows]), np.sin(c["heading"][rows])])
        pts = (
            np.column_stack([c["x"][rows], c["y"][rows]])[:, None, :]
            + s[None, :, None] * d[:, None, :]
        )
        pts = np.clip(pts, 0.0, np.asarray(t.size) - 1e-6)
        out[rows] = t.height_at(pts)
    return out


def groups(ds: Dataset) -> dict[str, np.ndarray]:
    """Row masks of the three groups (labelled rows only)."""
    prof = path_profiles(ds)
    jumps = np.abs(np.diff(prof, axis=1))
    lab = ds.labelled
    riser = ((jumps > 0.04) & (jumps < 0.2)).any(axis=1)
    up = np.diff(prof, axis=1)[:, :40]  # the first 2 m
    return {
        "stairs": lab & (ds.columns["kind"] == "stairs") & riser,
        "flat": lab & (np.ptp(prof, axis=1) < 0.03),
        "tall box": lab & (up > 0.3).any(axis=1),
    }


def stairs_split(ds: Dataset) -> dict[str, np.ndarray]:
    """Labelled rows of the ``stairs`` kind by the net height change over the first 2 m of the
    path: up (> 0.1 m), down (< -0.1 m), along a level (|change| < 0.02 m)."""
    prof = path_profiles(ds)
    net = prof[:, 40] - prof[:, 0]
    st = ds.labelled & (ds.columns["kind"] == "stairs")
    return {"up": st & (net > 0.1), "down": st & (net < -0.1), "level": st & (np.abs(net) < 0.02)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("datasets", nargs="+")
    args = ap.parse_args()
    names = ("stairs", "flat", "tall box")
    print("| data set | robot | " + " | ".join(f"{g} (rows, success)" for g in names) + " |")
    print("|---|---|---|---|---|")
    for path in args.datasets:
        ds = load_dataset(path)
        cells = []
        for m in groups(ds).values():
            rate = float(ds.columns["success"][m].mean()) if m.any() else float("nan")
            cells.append(f"{int(m.sum())}, {rate:.2f}")
        print(f"| `{path}` | {ds.robot} | " + " | ".join(cells) + " |")
    print("\nstairs kind by direction over the first 2 m (rows, success, walls, falls):")
    for path in args.datasets:
        ds = load_dataset(path)
        c = ds.columns
        parts = []
        for name, m in stairs_split(ds).items():
            walls, falls = (
                int((c["cause"][m] == "wall").sum()),
                int((c["cause"][m] == "fall").sum()),
            )
            rate = float(c["success"][m].mean()) if m.any() else float("nan")
            parts.append(f"{name}: {int(m.sum())}, {rate:.2f}, {walls}, {falls}")
        print(f"  {ds.robot}: " + "; ".join(parts))


if __name__ == "__main__":
    main()
