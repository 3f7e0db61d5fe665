"""What a data set holds (``vamos-sim data stats DIR [--json]``, ``vamos_sim/data/_cli.py``).

Success rate per terrain kind and per heading bin (over labelled rows: cause timeout, wall or
fall), counts of every cause, the class balance, what class balancing for training will need,
and the collection's throughput as its run record (``run.json``; an older data set: its
manifest) recorded it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vamos_sim.data.dataset import Dataset
from vamos_sim.data.labels import CAUSES
from vamos_sim.data.sampling import HEADING_BINS


def _rate(success: np.ndarray, mask: np.ndarray) -> float | None:
    n = int(mask.sum())
    return float(success[mask].mean()) if n else None


def dataset_stats(ds: Dataset) -> dict[str, Any]:
    """The statistics of ``ds`` as a JSON-ready dict (see the module docstring)."""
    c = ds.columns
    lab = ds.labelled
    success = np.asarray(c["success"], dtype=bool)
    n_pos = int((success & lab).sum())
    n_neg = int(lab.sum()) - n_pos
    kinds = list(dict.fromkeys(c["kind"].tolist()))
    per_kind = {}
    for k in kinds:
        m = c["kind"] == k
        per_kind[k] = {
            "rows": int(m.sum()),
            "labelled": int((m & lab).sum()),
            "success_rate": _rate(success, m & lab),
            "causes": {cause: int((m & (c["cause"] == cause)).sum()) for cause in CAUSES},
        }
    per_heading = {
        str(b * 360 // HEADING_BINS): _rate(success, (c["heading_bin"] == b) & lab)
        for b in range(HEADING_BINS)
    }
    minority = min(n_pos, n_neg)
    coll = dict(getattr(ds, "run", {}).get("collection") or {})  # run.json (older: manifest)
    steps, secs = coll.get("last_run_env_steps"), coll.get("last_run_seconds")
    return {
        "robot": ds.robot,
        "controller": ds.manifest["controller"],
        "rows": len(ds),
        "terrains": len(np.unique(c["terrain_index"])),
        "labelled": int(lab.sum()),
        "success_rate": _rate(success, lab),
        "causes": {cause: int((c["cause"] == cause).sum()) for cause in CAUSES},
        "per_kind": per_kind,
        "per_heading_deg": per_heading,
        "class_balance": {
            "positive": n_pos,
            "negative": n_neg,
            "positive_fraction": n_pos / (n_pos + n_neg) if n_pos + n_neg else None,
            # A class-balanced training set (the paper's) without repeats has 2 x the minority.
            "balanced_rows_without_repeats": 2 * minority,
            "oversample_minority_x": (max(n_pos, n_neg) / minority) if minority else None,
        },
        "throughput": {
            "env_steps": steps,
            "seconds": secs,
            "env_steps_per_s": (steps / secs) if steps and secs else None,
            "workers": coll.get("workers"),
            "machine": coll.get("machine"),
            "note": "of the last collect run that wrote shards",
        },
    }


def _fmt(v: float | None) -> str:
    return "   -" if v is None else f"{v:5.2f}"


def format_stats(s: dict[str, Any]) -> str:
    """The statistics as a few plain-text tables."""
    lines = [
        f"{s['robot']} data set: {s['rows']} rows on {s['terrains']} terrains, "
        f"{s['labelled']} labelled, success {_fmt(s['success_rate']).strip()}",
        f"controller {s['controller']['name']} ({s['controller']['hash'][:12]})",
        "",
        f"{'kind':<18}{'rows':>7}{'success':>9}  " + " ".join(f"{c:>10}" for c in CAUSES),
    ]
    for k, v in s["per_kind"].items():
        causes = " ".join(f"{v['causes'][c]:>10}" for c in CAUSES)
        lines.append(f"{k:<18}{v['rows']:>7}{_fmt(v['success_rate']):>9}  {causes}")
    total = " ".join(f"{s['causes'][c]:>10}" for c in CAUSES)
    lines.append(f"{'all':<18}{s['rows']:>7}{_fmt(s['success_rate']):>9}  {total}")
    lines += [
        "",
        "success by heading (deg): "
        + "  ".join(f"{h}: {_fmt(r).strip()}" for h, r in s["per_heading_deg"].items()),
    ]
    b = s["class_balance"]
    lines.append(
        f"class balance: {b['positive']} success / {b['negative']} failure; balancing without "
        f"repeats keeps {b['balanced_rows_without_repeats']} rows"
        + (
            f", or oversample the minority x{b['oversample_minority_x']:.2f}"
            if b["oversample_minority_x"]
            else ""
        )
    )
    t = s["throughput"]
    if t["env_steps_per_s"]:
        lines.append(
            f"throughput: {t['env_steps']} physics steps in {t['seconds']:.1f} s = "
            f"{t['env_steps_per_s']:,.0f}/s on {t['workers']} worker(s), {t['machine']}"
        )
    return "\n".join(lines)
