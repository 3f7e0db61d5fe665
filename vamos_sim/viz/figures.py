"""The paper's figures as PNG files, written beside the data they show (matplotlib, Agg).

Each ``*_figure`` function takes what it shows (a data set, a report's ``results.json``, a model
or run directory) and writes one PNG with :func:`vamos_sim.outputs.atomic_path`; it returns the
path. Figures never stand in for missing data: a robot without an affordance model gets a panel
that says so (and how to make one), a run without a per-iteration log is an error naming it.

=====================================  ========================================================
``dataset_figure(DIR)``                ``DIR/success_by_kind_heading.png``: a data set's success
                                       rate per terrain kind and heading bin (labelled rows)
``success_table_figure(DIR)``          ``DIR/success_table.png``: a ``bench --all`` report's
                                       table (success, interventions, time-outs per mode)
``path_choice_figure(DIR)``            ``DIR/path_choice.png``: ``cross-embodiment`` path
                                       choices per robot and mode (bars)
``training_figure(DIR)``               ``DIR/training_curve.png``: an affordance model's loss
                                       per epoch (``metrics.json``) or a policy run's return,
                                       curriculum level and falls per iteration (``train.log``)
``affordance_figure(OUT, models)``     the robots' dense affordance maps of one scene side by
                                       side (the paper's Spot vs Hound figure)
``probe_figure(report, OUT)``          ``OUT/probes.png`` of ``affordance-probe``: score and
                                       truth against distance, one panel per probed feature
=====================================  ========================================================
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vamos_sim.data.dataset import FIGURE_PNG
from vamos_sim.errors import UserError
from vamos_sim.outputs import atomic_path

log = logging.getLogger(__name__)

DPI = 100
"""Resolution of every figure (its pixel size is ``figsize * DPI``)."""
DATASET_PNG = FIGURE_PNG
SUCCESS_TABLE_PNG = "success_table.png"
PATH_CHOICE_PNG = "path_choice.png"
TRAINING_PNG = "training_curve.png"
FIGURE_SIZES: dict[str, tuple[float, float]] = {
    DATASET_PNG: (8.0, 4.5),
    PATH_CHOICE_PNG: (7.0, 4.0),
    TRAINING_PNG: (10.0, 4.0),
}
"""Figure size in inches of the fixed-size figures (the table and the maps grow with rows)."""


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    plt = _plt()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    plt.close(fig)
    log.info("wrote %s", path)
    return path


# -- data set ---------------------------------------------------------------------------------


def success_by_kind_heading(columns: dict[str, NDArray[Any]]) -> tuple[list[str], NDArray[Any]]:
    """(kinds, rates (kinds, 8)): success rate over labelled rows (cause timeout, wall or fall)
    per terrain kind and heading bin; NaN where a cell has no labelled row."""
    from vamos_sim.data.labels import LABEL_CAUSES
    from vamos_sim.data.sampling import HEADING_BINS

    kind = np.asarray(columns["kind"]).astype(str)
    cause = np.asarray(columns["cause"]).astype(str)
    lab = np.isin(cause, LABEL_CAUSES)
    ok = np.asarray(columns["success"], dtype=bool) & lab
    hb = np.asarray(columns["heading_bin"], dtype=np.int64)
    kinds = list(dict.fromkeys(kind.tolist()))
    rates = np.full((len(kinds), HEADING_BINS), np.nan)
    for i, k in enumerate(kinds):
        for b in range(HEADING_BINS):
            m = lab & (kind == k) & (hb == b)
            if m.any():
                rates[i, b] = ok[m].sum() / m.sum()
    return kinds, rates


def dataset_figure(data: str | Path, *, out: Path | None = None) -> Path:
    """A data set's success per kind and heading as a heat map (module docstring)."""
    from vamos_sim.data import load_dataset
    from vamos_sim.data.sampling import HEADING_BINS

    ds = load_dataset(data)
    kinds, rates = success_by_kind_heading(dict(ds.columns))
    plt = _plt()
    fig, ax = plt.subplots(figsize=FIGURE_SIZES[DATASET_PNG], constrained_layout=True)
    im = ax.imshow(rates, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    for i in range(len(kinds)):
        for b in range(HEADING_BINS):
            v = rates[i, b]
            ax.text(b, i, "-" if np.isnan(v) else f"{v:.2f}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(HEADING_BINS), [f"{b * 360 // HEADING_BINS}" for b in range(HEADING_BINS)])
    ax.set_yticks(range(len(kinds)), kinds)
    ax.set_xlabel("heading (deg)")
    ax.set_title(
        f"{ds.robot}: success by terrain kind and heading ({int(ds.labelled.sum())} labelled "
        f"of {len(ds)} rows)"
    )
    fig.colorbar(im, ax=ax, label="success rate")
    return _save(fig, Path(out) if out is not None else Path(data) / DATASET_PNG)


# -- benchmark report -------------------------------------------------------------------------


def _results(report: str | Path) -> dict[str, Any]:
    path = Path(report) / "results.json"
    if not Path(report).is_dir():
        what = "is a file, not a directory" if Path(report).exists() else "does not exist"
        raise UserError(
            f"no benchmark report at {str(report)!r}: it {what}; give the directory of a "
            "`vamos-sim bench --all --out DIR` report"
        )
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(
            f"{str(report)!r} has no results.json; give a `vamos-sim bench --all --out DIR` report"
        ) from None
    except ValueError as e:
        raise UserError(f"{str(path)!r} is not valid JSON ({e}); run the report again") from e
    if not isinstance(doc, dict):
        raise UserError(f"{str(path)!r} is not a bench report's results (not an object)")
    return doc


def success_table_figure(report: str | Path, *, out: Path | None = None) -> Path:
    """A ``bench --all`` report's success table as an image (module docstring)."""
    res = _results(report)
    header = ["scenario", "robot", "modulation", "success", "interv.", "time-outs", "path choice"]
    rows: list[list[str]] = []
    colours: list[list[Any]] = []
    plt = _plt()
    cmap = plt.get_cmap("RdYlGn")
    for key, summ in res.items():
        scenario, _, robot = key.partition("/")
        if "error" in summ:
            rows.append([scenario, robot, "-", "not run", "", "", str(summ["error"])[:40]])
            colours.append(["white"] * 3 + ["0.85"] + ["white"] * 3)
            continue
        for mode, s in summ.items():
            if not isinstance(s, dict):
                continue
            ch = ", ".join(f"{k} {v}" for k, v in s.get("choices", {}).items())
            rows.append(
                [
                    scenario,
                    robot,
                    mode.split("_")[0],
                    f"{s['success_rate']:.0%}",
                    str(s["interventions"]),
                    str(s["timeouts"]),
                    ch,
                ]
            )
            colours.append(["white"] * 3 + [cmap(0.15 + 0.7 * s["success_rate"])] + ["white"] * 3)
    if not rows:
        raise UserError(f"{str(report)!r}: results.json holds no benchmark rows")
    fig, ax = plt.subplots(figsize=(11.0, 0.6 + 0.28 * (len(rows) + 1)))
    ax.axis("off")
    table = ax.table(
        cellText=rows, colLabels=header, cellColours=colours, loc="center", cellLoc="left"
    )
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.auto_set_column_width(list(range(len(header))))
    ax.set_title("closed-loop benchmarks: with and without modulation", fontsize=10)
    fig.tight_layout()
    return _save(fig, Path(out) if out is not None else Path(report) / SUCCESS_TABLE_PNG)


def path_choice_figure(
    report: str | Path, *, scenario: str = "cross-embodiment", out: Path | None = None
) -> Path:
    """Path choices of ``scenario`` per robot and mode as grouped bars (module docstring)."""
    res = _results(report)
    groups: list[tuple[str, dict[str, int]]] = []
    for key, summ in res.items():
        sc, _, robot = key.partition("/")
        if sc != scenario:
            continue
        if "error" in summ:
            groups.append((f"{robot}\n(not run)", {}))
            continue
        for mode, s in summ.items():
            if isinstance(s, dict) and "choices" in s:
                groups.append((f"{robot}\n{mode.split('_')[0]}", dict(s["choices"])))
    if not groups:
        raise UserError(f"{str(report)!r}: results.json has no {scenario!r} rows")
    names = sorted({c for _, ch in groups for c in ch})
    plt = _plt()
    fig, ax = plt.subplots(figsize=FIGURE_SIZES[PATH_CHOICE_PNG], constrained_layout=True)
    width = 0.8 / max(1, len(names))
    x = np.arange(len(groups))
    for j, name in enumerate(names):
        ax.bar(
            x + (j - (len(names) - 1) / 2) * width,
            [ch.get(name, 0) for _, ch in groups],
            width,
            label=name,
        )
    for i, (_, ch) in enumerate(groups):
        if not ch:
            ax.text(i, 0.1, "no model", ha="center", va="bottom", fontsize=8, rotation=90)
    ax.set_xticks(x, [g for g, _ in groups])
    ax.set_ylabel("runs")
    ax.set_title(f"{scenario}: path choice per robot and modulation")
    if names:
        ax.legend(title="first region entered")
    return _save(fig, Path(out) if out is not None else Path(report) / PATH_CHOICE_PNG)


# -- training curves --------------------------------------------------------------------------

_IT = re.compile(
    r"\bit (?P<it>\d+)\s+steps (?P<steps>\d+)\s+active (?P<active>[\d.]+) s\s+"
    r"return (?P<ret>-?[\d.]+)\s+len (?P<len>[\d.]+)\s+level (?P<level>-?[\d.]+)\s+"
    r"falls (?P<falls>[\d.]+)"
)


def policy_history(log_text: str) -> dict[str, NDArray[np.float64]]:
    """``train-policy``'s per-iteration log lines (``it N  steps S  active A s  return R  len L
    level V  falls F ...``) -> columns ``it, steps, active_s, return, length, level, falls``
    (a resumed run's repeated iterations: the last one wins)."""
    by_it: dict[int, tuple[float, ...]] = {}
    for m in _IT.finditer(log_text):
        by_it[int(m["it"])] = tuple(
            float(m[k]) for k in ("it", "steps", "active", "ret", "len", "level", "falls")
        )
    vals = np.array([by_it[k] for k in sorted(by_it)], dtype=np.float64).reshape(-1, 7)
    names = ("it", "steps", "active_s", "return", "length", "level", "falls")
    return {n: vals[:, j] for j, n in enumerate(names)}


def training_figure(run: str | Path, *, out: Path | None = None) -> Path:
    """The training curve of a trained model (module docstring): an affordance model directory
    (its ``metrics.json`` ``history``) or a ``train-policy`` run directory (its ``train.log``)."""
    d = Path(run)
    if not d.is_dir():
        what = "is a file, not a directory" if d.exists() else "does not exist"
        raise UserError(
            f"no model or run at {str(d)!r}: it {what}; give a `vamos-sim train-affordance "
            "--out DIR` model or a `vamos-sim train-policy --out DIR` run directory"
        )
    dest = Path(out) if out is not None else d / TRAINING_PNG
    plt = _plt()
    if (d / "metrics.json").is_file():
        doc = json.loads((d / "metrics.json").read_text(encoding="utf-8"))
        hist = doc.get("history") or []
        if not hist:
            raise UserError(f"{str(d)!r}: metrics.json has no training history")
        ep = [h["epoch"] for h in hist]
        fig, axes = plt.subplots(1, 2, figsize=FIGURE_SIZES[TRAINING_PNG], constrained_layout=True)
        axes[0].plot(ep, [h["train_loss"] for h in hist], label="train (balanced batches)")
        no_val = doc.get("metrics", {}).get("stopped_on") == "train"
        watched = "training rows: no validation terrains" if no_val else "validation"
        axes[0].plot(ep, [h["val_loss"] for h in hist], label=f"{watched} (class-balanced)")
        best = int(np.argmin([h["val_loss"] for h in hist]))
        axes[0].axvline(ep[best], color="0.5", ls="--", lw=1, label=f"kept: epoch {ep[best]}")
        axes[0].set_xlabel("epoch")
        axes[0].set_ylabel("loss")
        axes[0].legend()
        robot = _manifest_field(d, "robot")
        axes[0].set_title(f"affordance model ({robot}): loss per epoch")
        per_kind = doc.get("metrics", {}).get("val", {}).get("per_kind", {})
        kinds = list(per_kind)
        auc = [per_kind[k].get("roc_auc") or np.nan for k in kinds]
        axes[1].barh(kinds, auc, color="tab:green")
        axes[1].set_xlim(0.5, 1.0)
        axes[1].set_xlabel("validation ROC-AUC (kept model)")
        axes[1].set_title("no validation terrains" if no_val else "per terrain kind")
        return _save(fig, dest)
    if (d / "train.log").is_file():
        h = policy_history((d / "train.log").read_text(encoding="utf-8", errors="replace"))
        if not len(h["it"]):
            raise UserError(f"{str(d / 'train.log')!r} holds no `it N  steps ...` lines")
        fig, axes = plt.subplots(1, 3, figsize=FIGURE_SIZES[TRAINING_PNG], constrained_layout=True)
        steps_m = h["steps"] / 1e6
        for ax, key, label in (
            (axes[0], "return", "mean episode return"),
            (axes[1], "level", "mean curriculum level"),
            (axes[2], "falls", "fall rate per step"),
        ):
            ax.plot(steps_m, h[key], lw=0.6, color="0.7")
            k = max(1, len(steps_m) // 50)
            # Trailing mean over k iterations (no edge effects: only whole windows are drawn).
            smooth = np.convolve(h[key], np.ones(k) / k, mode="valid")
            ax.plot(steps_m[k - 1 :], smooth, color="tab:blue", label=f"mean of {k}")
            ax.set_xlabel("env steps (millions)")
            ax.set_title(label)
        fig.suptitle(
            f"locomotion policy: {int(h['it'][-1])} iterations, {h['active_s'][-1] / 3600:.1f} h"
        )
        return _save(fig, dest)
    hint = ""
    if (d / "progress.json").is_file():
        hint = (
            " (progress.json holds only the last iteration; the curve needs the run's "
            "train.log: give the train-policy --out directory)"
        )
    raise UserError(
        f"{str(d)!r} has neither an affordance model's metrics.json nor a train-policy run's "
        f"train.log{hint}"
    )


def _manifest_field(d: Path, key: str) -> str:
    try:
        return str(json.loads((d / "manifest.json").read_text(encoding="utf-8")).get(key, "?"))
    except (OSError, ValueError):
        return "?"


# -- affordance maps side by side -------------------------------------------------------------


def affordance_figure(
    out: Path,
    models: Sequence[str],
    *,
    terrain: str = "stairs_ramp",
    seed: int = 0,
    index: int = 0,
    cell_size: float = 0.1,
) -> tuple[Path, dict[str, str]]:
    """The paper's figure: the scene, then for each of ``models`` (a robot's name: the model it
    ships; or a model directory) the minimum over the 8 headings and heading +x. A model that
    cannot be loaded gets a panel naming why (and the command that trains one) instead of a map;
    if none loads this is an error. Returns (the PNG, {model: why it is missing})."""
    from vamos_sim import affordance as aff
    from vamos_sim.affordance.maps import resample, resolve_terrain, save_figure

    if out.suffix.lower() != ".png":
        raise UserError(f"--out {str(out)!r} must end in .png")
    if not models:
        raise UserError("--model needs at least one robot name or model directory")
    scene = resample(resolve_terrain(terrain, seed=seed, index=index), cell_size)
    maps: dict[str, NDArray[np.float32] | None] = {}
    missing: dict[str, str] = {}
    for m in models:
        try:
            model = aff.load(m)
        except (FileNotFoundError, ValueError) as e:
            missing[m] = str(e)  # said once, by the caller (the CLI prints each), or the error
            maps[m] = None
            continue
        maps[m] = model.dense(scene.heights, scene.cell_size)
    if len(missing) == len(models):
        raise UserError(f"no affordance model could be loaded: {next(iter(missing.values()))}")
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(out, scene, maps, "min", missing=missing, dpi=DPI)
    log.info("wrote %s", out)
    return out, missing


# -- the affordance probe suite ---------------------------------------------------------------

PROBES_PNG = "probes.png"


def probe_figure(report: dict[str, Any], out: Path) -> Path:
    """Score and truth against distance, one panel per probed feature: for each heading the
    model's score (line) and the rollouts' success rate (open markers; borderline probes
    grey-filled), the 0.5 decision line, and the horizon's reach along the face's normal at
    heading 0 (dotted). ``report``: ``ProbeReport.to_dict()`` (``vamos-sim affordance-probe``'s
    ``report.json``)."""
    probes = report["probes"]
    features = list(dict.fromkeys(p["feature"] for p in probes))
    headings = sorted({p["heading_deg"] for p in probes})
    ncols = min(len(features), 9)
    nrows = -(-len(features) // ncols)
    plt = _plt()
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(1.9 * ncols + 0.6, 1.7 * nrows + 0.9), squeeze=False,
        sharex=True, sharey=True, constrained_layout=True,
    )  # fmt: skip
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(len(headings), 1)))
    reach = float(report["summary"]["reach_m"])
    for ax, name in zip(axes.ravel(), features, strict=False):
        for h, c in zip(headings, colours, strict=True):
            ps = sorted(
                (p for p in probes if p["feature"] == name and p["heading_deg"] == h),
                key=lambda p: p["distance_m"],
            )
            d = [p["distance_m"] for p in ps]
            ax.plot(d, [p["score"] for p in ps], "-", color=c, lw=1.2, label=f"{h:g} deg")
            for p in ps:
                if p["truth"] is None:
                    continue
                face = "0.6" if p["status"] == "borderline" else "none"
                ax.plot(p["distance_m"], p["truth"], "o", ms=3.5, mfc=face, mec=c, mew=0.9)
        ax.axhline(0.5, color="0.6", lw=0.6)
        ax.axvline(reach, color="0.6", lw=0.6, ls=":")
        o = report["summary"]["by_feature"].get(name, {})
        a = o.get("agreement")
        ax.set_title(f"{name}" + ("" if a is None else f"  {a:.2f}"), fontsize=7)
        ax.tick_params(labelsize=6)
        ax.set_ylim(-0.05, 1.05)
    for ax in axes.ravel()[len(features) :]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("distance to face (m)", fontsize=7)
    for ax in axes[:, 0]:
        ax.set_ylabel("score / success", fontsize=7)
    axes[0, 0].legend(fontsize=6, loc="lower right", title="line: score, o: truth",
                      title_fontsize=6)  # fmt: skip
    o = report["summary"]["overall"]
    fig.suptitle(
        f"{report['robot']}: affordance probes, agreement {o['agree']}/{o['probes']} scored "
        f"(title: per feature)",
        fontsize=9,
    )
    return _save(fig, out)
