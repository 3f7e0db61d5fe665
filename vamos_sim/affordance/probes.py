"""The probe suite: does an affordance model agree with its robot's own rollouts on primitive
scenes it was not trained on?

``run_probes("hound", ProbeSuite())`` builds the scenes of ``_probe_scenes`` (one feature
on flat ground each: steps up, ledges down, boxes, a wall, ditches, slopes up, down and across,
stair flights up and down), places probes before each feature at ``distances_m`` from its face
and at each of ``headings_deg`` (0 = square to the face; the path from a probe meets the face at
the same point whatever the heading), and asks two things of every probe:

- **truth**: the robot's own controller rolled out from ``starts`` points a few cm apart across
  the probe's heading (``start_spacing_m``), labelled by ``vamos_sim.data``'s rules
  (``label_rollouts_batch``: every probe's rollouts in one engine batch, the scenes side by side).
  The truth is the success rate over the labelled rollouts; a probe whose rate lies in
  ``BORDERLINE`` (the rollouts split) is *borderline*: reported, not scored; one with fewer than
  half its rollouts labelled (``off_map``, ``start_fall``, diverged) is *unlabelled*, likewise.
- **score**: the model's ``score`` at the probe's point and heading on the scene's map.

A scored probe *agrees* when ``score >= 0.5`` and the majority of its rollouts succeeded, or
``score < 0.5`` and the majority failed. The report (``ProbeReport``): agreement overall, by
feature family, by feature, by distance (probes whose path to the face is longer than the robot
travels in one horizon, ``command_speed x horizon_s``, are their own group ``beyond_reach``), the
disagreements listed, the steps-up acceptance subset of issue 26 (0.10-0.30 m from 0.5-2 m), and
monotonicity in distance: along each (feature, heading) series, every drop of the score by more
than ``MONOTONE_TOL`` from a nearer probe to a farther one (the farther from a feature, the
fewer rollouts reach it, so the truth never falls with distance; the model's score should not).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vamos_sim.affordance._model import AffordanceModel, load, weights_sha256
from vamos_sim.affordance._probe_scenes import (
    CROSS_Y,
    FACE_X,
    FEATURES,
    families,
    family,
    scene,
)
from vamos_sim.data.labels import LABEL_CAUSES, LabelConfig
from vamos_sim.data.rollouts import label_rollouts_batch
from vamos_sim.data.rows import controller_identity
from vamos_sim.errors import ConfigError, UserError, check_field
from vamos_sim.robots import check_robot, get_robot

#: A probe whose rollouts succeed at a rate in this closed interval is borderline (not scored).
BORDERLINE = (0.3, 0.7)
#: A score that falls by more than this from one distance to the next farther one breaks
#: monotonicity.
MONOTONE_TOL = 0.1
#: The issue's acceptance subset: isolated steps up of these heights (m) from these distances.
STEP_SUBSET = {"rise_m": (0.10, 0.30), "distance_m": (0.5, 2.0)}


@dataclass(frozen=True, kw_only=True)
class ProbeSuite:
    """Which probes, and how each one's truth is rolled out."""

    features: tuple[str, ...] | None = None
    """Features (``step_up_0.15``) or families (``step_up``) to probe; default all of them."""
    distances_m: tuple[float, ...] = (0.3, 0.6, 1.0, 1.5, 2.0, 2.5, 3.0)
    """Distances of the probes from the feature's face, metres, in (0, 3.5]."""
    headings_deg: tuple[float, ...] = (0.0, 30.0, 45.0)
    """Headings of the probes, degrees from square to the face, in [0, 60]."""
    starts: int = 5
    """Rollouts per probe (>= 1; the issue asks >= 5), ``start_spacing_m`` apart across the
    heading, centred on the probe."""
    start_spacing_m: float = 0.02
    """Distance between neighbouring starts of a probe, metres, in [0, 0.1]."""
    num_threads: int | None = None
    """Engine threads (default: one per available CPU)."""

    def __post_init__(self) -> None:
        d, h = self.distances_m, self.headings_deg
        check_field(
            len(d) > 0 and all(0 < x <= 3.5 for x in d), "distances_m", "metres in (0, 3.5]", d
        )
        check_field(len(h) > 0 and all(0 <= x <= 60 for x in h), "headings_deg", "in [0, 60]", h)
        for name, values in (("distances_m", d), ("headings_deg", h)):
            check_field(len(set(values)) == len(values), name, "distinct values", values)
        n = self.starts
        check_field(isinstance(n, int) and n >= 1, "starts", "a whole number >= 1", n)
        sp = self.start_spacing_m
        check_field(0 <= sp <= 0.1, "start_spacing_m", "metres in [0, 0.1]", sp)
        if self.features is not None:
            unknown = [f for f in self.features if f not in FEATURES and f not in families()]
            if unknown or not self.features:
                raise ConfigError(
                    f"features must be features or families of the suite, got {unknown or '()'}; "
                    f"families: {', '.join(families())}; features: {', '.join(FEATURES)}",
                    "features",
                )

    def feature_names(self) -> list[str]:
        """The features probed, in the suite's order."""
        want = self.features
        return [f for f in FEATURES if want is None or f in want or family(f) in want]


@dataclass(frozen=True)
class ProbeReport:
    """What ``run_probes`` found. ``probes``: one dict per probe (``feature``, ``family``,
    ``distance_m``, ``heading_deg``, ``path_m`` to the face, ``beyond_reach``, ``score``,
    ``truth`` (success rate of the labelled rollouts; None if none), ``labelled``, ``causes``
    (count per cause), ``status`` ``scored`` / ``borderline`` / ``unlabelled``, ``agree`` (None
    unless scored)); ``summary``: the figures (module doc); ``settings``: what defines it."""

    robot: str
    probes: list[dict[str, Any]]
    summary: dict[str, Any]
    settings: dict[str, Any]
    timings: dict[str, float] = field(default_factory=dict)
    """Seconds: ``rollouts``, ``scores``, ``total``; and ``rollouts_n``, their number."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: robot, settings, summary, timings, probes."""
        return {
            "robot": self.robot,
            "settings": self.settings,
            "summary": self.summary,
            "timings": self.timings,
            "probes": self.probes,
        }

    def json_line(self) -> dict[str, Any]:
        """``{"robot", "probes" (scored), "agree", "agreement", "by_feature"}``: the command's
        last ``--json`` line."""
        s = self.summary
        return {
            "robot": self.robot,
            "probes": s["overall"]["probes"],
            "agree": s["overall"]["agree"],
            "agreement": s["overall"]["agreement"],
            "by_feature": s["by_family"],
        }


def probe_geometry(
    distance_m: float, heading_deg: float, n: int, spacing_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """The starts of one probe: ``(starts (n, 2) metres, tile frame; centre (2,); path_m)``.
    The centre lies ``distance_m`` before the face, its path along ``heading_deg`` meets the
    face at ``(FACE_X, CROSS_Y)`` after ``path_m``; the starts are spread across the heading."""
    a = math.radians(heading_deg)
    centre = np.array([FACE_X - distance_m, CROSS_Y - distance_m * math.tan(a)])
    across = np.array([-math.sin(a), math.cos(a)])
    k = np.arange(n) - 0.5 * (n - 1)
    return centre + np.outer(k * spacing_m, across), centre, distance_m / math.cos(a)


def load_probed(robot: str, affordance: str | None = None) -> AffordanceModel:
    """The model to probe: ``affordance`` (a model directory) or, None, the robot's shipped
    one; it must be ``robot``'s (a registered robot: one-line errors otherwise)."""
    check_robot(robot)
    if affordance is not None and not str(affordance).strip():
        raise UserError("--affordance must name a model directory (or be left out)")
    return load(robot if affordance is None else affordance, robot=robot)


def settings_of(robot: str, cfg: ProbeSuite, affordance: str | None = None) -> dict[str, Any]:
    """What defines a report (its manifest's settings): the probes, the model's weights and the
    robot's controller; no path."""
    from vamos_sim import __version__

    check_robot(robot)
    return {
        "robot": robot,
        "controller": controller_identity(get_robot(robot)),
        "affordance_sha256": weights_sha256(robot if affordance is None else affordance),
        "features": cfg.feature_names(),
        "distances_m": list(cfg.distances_m),
        "headings_deg": list(cfg.headings_deg),
        "starts": cfg.starts,
        "start_spacing_m": cfg.start_spacing_m,
        "package_version": __version__,
    }


#: The settings a report's truth depends on: another report with these equal holds the same
#: rollouts, whatever model it scored (``run_probes(truth=...)``).
TRUTH_SETTINGS = (
    "robot", "controller", "features", "distances_m", "headings_deg", "starts", "start_spacing_m"
)  # fmt: skip


def run_probes(
    robot: str,
    cfg: ProbeSuite | None = None,
    *,
    affordance: str | None = None,
    truth: Mapping[str, Any] | None = None,
) -> ProbeReport:
    """Roll out ``robot`` and score its model on every probe of ``cfg`` (default the whole
    suite; module doc). The model: ``affordance`` (a directory), else the robot's shipped one,
    loaded first, so that a missing one fails before any rollout. truth: an earlier report
    (``ProbeReport.to_dict()``, ``report.json``) of the same ``TRUTH_SETTINGS`` (the same robot
    and controller identity, the same probes) whose rollouts are reused instead of rolled out
    again: a model probed in seconds; another controller or other probes are a
    ``UserError`` naming what differs."""
    t0 = time.perf_counter()
    cfg = cfg or ProbeSuite()
    model = load_probed(robot, affordance)
    spec = get_robot(robot)
    settings = settings_of(robot, cfg, affordance)
    names = cfg.feature_names()
    tiles = [scene(n) for n in names]
    grid = [(d, h) for d in cfg.distances_m for h in cfg.headings_deg]
    geo = [probe_geometry(d, h, cfg.starts, cfg.start_spacing_m) for d, h in grid]
    labels = LabelConfig()
    t1 = time.perf_counter()
    if truth is None:
        outcomes, rolled = _roll_out(spec, cfg, tiles, grid, geo, labels), len(names) * len(geo)
    else:
        outcomes, rolled = reused_outcomes(truth, settings, names, grid), 0
    t2 = time.perf_counter()
    centres = np.array([g[1] for g in geo])
    heads = np.radians([h for _, h in grid])
    scores = [model.score(t.heights, t.cell_size, centres, heads) for t in tiles]
    t3 = time.perf_counter()
    reach = spec.command_speed * labels.horizon_s
    probes = [
        _probe(name, d, h, geo[j][2], reach, float(scores[i][j]), outcomes[i][j], cfg.starts)
        for i, name in enumerate(names)
        for j, (d, h) in enumerate(grid)
    ]
    return ProbeReport(
        robot=robot,
        probes=probes,
        summary=summarise(probes, reach_m=reach),
        settings=settings,
        timings={
            "rollouts": round(t2 - t1, 2),
            "scores": round(t3 - t2, 3),
            "total": round(time.perf_counter() - t0, 2),
            "rollouts_n": rolled * cfg.starts,
        },
    )


Outcome = dict[str, Any]
"""What a probe's rollouts say: ``{truth, labelled, causes}`` (``ProbeReport.probes``)."""


def _roll_out(
    spec: Any,
    cfg: ProbeSuite,
    tiles: Sequence[Any],
    grid: Sequence[tuple[float, float]],
    geo: Sequence[tuple[NDArray[np.float64], NDArray[np.float64], float]],
    labels: LabelConfig,
) -> list[list[Outcome]]:
    """Every probe's rollouts in one engine batch (the tiles side by side): ``[feature][probe]``
    outcomes."""
    starts = np.concatenate([g[0] for g in geo])
    headings = np.repeat(np.radians([h for _, h in grid]), cfg.starts)
    lab = label_rollouts_batch(
        spec,
        tiles,
        [starts] * len(tiles),
        [headings] * len(tiles),
        seed=0,
        num_threads=cfg.num_threads,
        config=labels,
    )
    per, n = len(grid) * cfg.starts, cfg.starts
    return [
        [outcome(lab.success[i * per + j * n : i * per + (j + 1) * n],
                 lab.cause[i * per + j * n : i * per + (j + 1) * n]) for j in range(len(grid))]
        for i in range(len(tiles))
    ]  # fmt: skip


def outcome(success: NDArray[np.bool_], cause: NDArray[np.str_]) -> Outcome:
    """A probe's outcome from its rollouts' ``success`` and ``cause`` (n,): the success rate of
    the labelled ones (cause timeout, wall or fall; None if none), how many, and the causes."""
    labelled = np.isin(cause, LABEL_CAUSES)
    n = int(labelled.sum())
    return {
        "truth": float(success[labelled].mean()) if n else None,
        "labelled": n,
        "causes": {str(c): int((cause == c).sum()) for c in np.unique(cause)},
    }


def reused_outcomes(
    doc: Mapping[str, Any],
    settings: Mapping[str, Any],
    names: Sequence[str],
    grid: Sequence[tuple[float, float]],
) -> list[list[Outcome]]:
    """The outcomes of an earlier report ``doc`` for these probes, ``[feature][probe]``, if it
    was rolled out with the same ``TRUTH_SETTINGS`` (else a one-line ``UserError``)."""
    old = doc.get("settings") if isinstance(doc, Mapping) else None
    if not isinstance(old, Mapping) or not isinstance(doc.get("probes"), list):
        raise UserError("--truth: not a probe report (no settings or probes in its report.json)")
    differ = [k for k in TRUTH_SETTINGS if old.get(k) != settings[k]]
    if differ:
        raise UserError(
            f"--truth: its rollouts differ from these probes' in {', '.join(differ)} (another "
            "controller, robot or probe set); leave --truth out to roll them out again"
        )
    by_key = {(p["feature"], p["distance_m"], p["heading_deg"]): p for p in doc["probes"]}
    try:
        return [
            [{k: by_key[(n, d, h)][k] for k in ("truth", "labelled", "causes")} for d, h in grid]
            for n in names
        ]
    except KeyError as e:
        raise UserError(
            f"--truth: its report.json lacks the probe {e}; leave --truth out"
        ) from None


def _probe(
    name: str,
    distance: float,
    heading: float,
    path: float,
    reach: float,
    score: float,
    out: Outcome,
    starts: int,
) -> dict[str, Any]:
    """One probe's record (``ProbeReport.probes``) from its outcome of ``starts`` rollouts."""
    truth = out["truth"]
    if truth is None or 2 * out["labelled"] < starts:
        status, agree = "unlabelled", None
    elif BORDERLINE[0] <= truth <= BORDERLINE[1]:
        status, agree = "borderline", None
    else:
        status, agree = "scored", bool((score >= 0.5) == (truth > 0.5))
    return {
        "feature": name,
        "family": family(name),
        "distance_m": distance,
        "heading_deg": heading,
        "path_m": round(path, 4),
        "beyond_reach": bool(path > reach),
        "score": round(score, 4),
        "truth": truth,
        "labelled": out["labelled"],
        "causes": out["causes"],
        "status": status,
        "agree": agree,
    }


def _tally(probes: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """``{probes (scored), agree, agreement (None if none), borderline, unlabelled}``."""
    ps = list(probes)
    scored = [p for p in ps if p["status"] == "scored"]
    k = sum(bool(p["agree"]) for p in scored)
    return {
        "probes": len(scored),
        "agree": k,
        "agreement": round(k / len(scored), 4) if scored else None,
        "borderline": sum(p["status"] == "borderline" for p in ps),
        "unlabelled": sum(p["status"] == "unlabelled" for p in ps),
    }


def _group(probes: Sequence[dict[str, Any]], key: str) -> dict[str, Any]:
    out: dict[str, list[dict[str, Any]]] = {}
    for p in probes:
        out.setdefault(str(p[key]), []).append(p)
    return {k: _tally(v) for k, v in out.items()}


def monotonicity(probes: Sequence[dict[str, Any]], what: str = "score") -> dict[str, Any]:
    """Along each (feature, heading) series in order of distance: ``{series, monotone,
    broken: [{feature, heading_deg, distances_m, values}]}``, a series broken where ``what``
    (``score`` or ``truth``) falls by more than ``MONOTONE_TOL`` from one distance to the next
    farther one (probes without a truth are skipped for ``truth``)."""
    series: dict[tuple[str, float], list[tuple[float, float]]] = {}
    for p in probes:
        if p[what] is not None:
            series.setdefault((p["feature"], p["heading_deg"]), []).append(
                (p["distance_m"], float(p[what]))
            )
    broken = []
    for (name, heading), pts in series.items():
        pts.sort()
        values = [v for _, v in pts]
        if any(b < a - MONOTONE_TOL for a, b in itertools.pairwise(values)):
            broken.append(
                {
                    "feature": name,
                    "heading_deg": heading,
                    "distances_m": [d for d, _ in pts],
                    "values": [round(v, 3) for v in values],
                }
            )
    return {"series": len(series), "monotone": len(series) - len(broken), "broken": broken}


def _in_step_subset(p: dict[str, Any]) -> bool:
    if p["family"] != "step_up":
        return False
    rise = float(p["feature"].rsplit("_", 1)[1])
    (r0, r1), (d0, d1) = STEP_SUBSET["rise_m"], STEP_SUBSET["distance_m"]
    return r0 - 1e-9 <= rise <= r1 + 1e-9 and d0 <= p["distance_m"] <= d1


def summarise(probes: Sequence[dict[str, Any]], *, reach_m: float) -> dict[str, Any]:
    """The report's figures from its probes (module doc). ``by_distance``: the probes within
    reach by distance, then ``beyond_reach``."""
    within = [p for p in probes if not p["beyond_reach"]]
    by_distance = _group(within, "distance_m")
    by_distance["beyond_reach"] = _tally(p for p in probes if p["beyond_reach"])
    failures = [p for p in probes if p["status"] == "scored" and not p["agree"]]
    return {
        "overall": _tally(probes),
        "by_family": _group(probes, "family"),
        "by_feature": _group(probes, "feature"),
        "by_distance": by_distance,
        "by_heading": _group(probes, "heading_deg"),
        "steps_up_0.10_0.30_from_0.5_2m": _tally(p for p in probes if _in_step_subset(p)),
        "monotone_score": monotonicity(probes, "score"),
        "monotone_truth": monotonicity(probes, "truth"),
        "failures": failures,
        "reach_m": reach_m,
        "borderline_range": list(BORDERLINE),
    }


def _rate(t: dict[str, Any]) -> str:
    a = t["agreement"]
    return f"{t['agree']}/{t['probes']}" + ("" if a is None else f" = {a:.3f}")


def format_report(report: ProbeReport, *, max_failures: int = 40) -> str:
    """The report as text: agreement overall, by family, by distance, the step subset,
    monotonicity and the disagreements (at most ``max_failures``; all in ``report.json``)."""
    s = report.summary
    o = s["overall"]
    lines = [
        f"{report.robot}: {len(report.probes)} probes, {o['probes']} scored, agreement "
        f"{_rate(o)} ({o['borderline']} borderline, {o['unlabelled']} unlabelled; rollouts "
        f"{report.timings.get('rollouts_n')} in {report.timings.get('rollouts')} s)",
        "",
        f"{'family':<16}{'scored':>8}{'agree':>8}{'agreement':>11}{'borderline':>12}",
    ]
    for name, t in s["by_family"].items():
        a = "-" if t["agreement"] is None else f"{t['agreement']:.3f}"
        lines.append(f"{name:<16}{t['probes']:>8}{t['agree']:>8}{a:>11}{t['borderline']:>12}")
    lines += ["", f"by distance (m; beyond_reach: path to the face > {s['reach_m']:g} m):"]
    lines.append("  " + "  ".join(f"{k}: {_rate(t)}" for k, t in s["by_distance"].items()))
    lines.append("by heading (deg): " + "  ".join(f"{k}: {_rate(t)}" for k, t in
                                                  s["by_heading"].items()))  # fmt: skip
    lines.append(f"steps up 0.10-0.30 m from 0.5-2 m: {_rate(s['steps_up_0.10_0.30_from_0.5_2m'])}")
    for what in ("score", "truth"):
        m = s[f"monotone_{what}"]
        lines.append(
            f"monotone in distance ({what}): {m['monotone']}/{m['series']} series"
            + (f"; broken: {', '.join(_series(b) for b in m['broken'][:8])}" if m["broken"] else "")
            + (f" (+{len(m['broken']) - 8} more)" if len(m["broken"]) > 8 else "")
        )
    fails = s["failures"]
    lines += ["", f"disagreements ({len(fails)}):"]
    for p in fails[:max_failures]:
        causes = ", ".join(f"{k} {v}" for k, v in p["causes"].items())
        lines.append(
            f"  {p['feature']:<18} {p['distance_m']:>4g} m {p['heading_deg']:>4g} deg  score "
            f"{p['score']:.3f}  truth {p['truth']:.2f} ({causes})"
            + ("  [beyond reach]" if p["beyond_reach"] else "")
        )
    if len(fails) > max_failures:
        lines.append(f"  ... {len(fails) - max_failures} more in report.json")
    return "\n".join(lines)


def _series(b: dict[str, Any]) -> str:
    return f"{b['feature']}@{b['heading_deg']:g}deg {b['values']}"
