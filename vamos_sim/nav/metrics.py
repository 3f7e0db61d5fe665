"""The paper's closed-loop metrics, from :class:`~vamos_sim.nav.runner.RunResult` lists.

Per selection mode: success rate, interventions on successful runs (their total), time-outs
(a count), path choices (runs per first region entered, e.g. stairs / ramp), and for finding
the failing link: failure causes and, over all planning steps, how often the chosen candidate
followed each route.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

from vamos_sim.nav.runner import RunResult


def summarise(results: Sequence[RunResult]) -> dict[str, Any]:
    """One mode's runs -> ``{"success_rate", "interventions", "timeouts", "choices", "runs",
    "causes", "chosen_routes", "mean_time_s"}`` (``interventions``: total over successful
    runs; ``choices``: runs per region, ``none`` for runs that entered none)."""
    n = len(results)
    ok = [r for r in results if r.success]
    return {
        "runs": n,
        "success_rate": round(len(ok) / n, 4) if n else 0.0,
        "interventions": sum(r.interventions for r in ok),
        "timeouts": sum(r.cause == "timeout" for r in results),
        "choices": dict(sorted(Counter(r.choice for r in results).items())),
        "causes": dict(sorted(Counter(r.cause for r in results).items())),
        "chosen_routes": dict(sorted(Counter(c for r in results for c in r.chosen).items())),
        "mean_time_s": round(sum(r.time_s for r in ok) / len(ok), 2) if ok else None,
    }


def by_mode(results: Sequence[RunResult]) -> dict[str, dict[str, Any]]:
    """``{"with_modulation": summary, "without_modulation": summary}`` (the modes present)."""
    out = {}
    for mode in ("with", "without"):
        rs = [r for r in results if r.mode == mode]
        if rs:
            out[f"{mode}_modulation"] = summarise(rs)
    return out


def format_table(title: str, summaries: dict[str, dict[str, Any]]) -> str:
    """A plain-text table of :func:`by_mode`'s output."""
    lines = [title, f"{'':22s} {'success':>8s} {'interv.':>8s} {'timeouts':>8s}  choices / causes"]
    for name, s in summaries.items():
        ch = ", ".join(f"{k} {v}" for k, v in s["choices"].items())
        ca = ", ".join(f"{k} {v}" for k, v in s["causes"].items())
        lines.append(
            f"{name:22s} {s['success_rate']:>8.0%} {s['interventions']:>8d} {s['timeouts']:>8d}"
            f"  {ch} / {ca}"
        )
    return "\n".join(lines)


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a success rate, ``successes`` of ``n`` (95% by default)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (round(max(0.0, c - h), 4), round(min(1.0, c + h), 4))


def barn_score(
    success: bool, time_s: float, optimal_s: float, lo: float = 2.0, hi: float = 8.0
) -> float:
    """BARN's score of one run: ``success * OT / clip(AT, lo * OT, hi * OT)``, ``OT`` the
    optimal time and ``AT`` the run's (its ROS 1 ``run.py``: lo 2, hi 8; its ROS 2 evaluator
    clips at 4 OT: ``lo=4``)."""
    if not success:
        return 0.0
    return float(optimal_s / min(max(time_s, lo * optimal_s), hi * optimal_s))


def summarise_worlds(
    results: Sequence[RunResult], optimal_s: Sequence[float], *, lo: float = 2.0, hi: float = 8.0
) -> dict[str, Any]:
    """One mode's world runs (``optimal_s[i]``: run i's world's OT) -> ``{"runs",
    "success_rate", "success_ci", "score", "interventions", "interventions_per_success",
    "timeouts", "causes"}`` (``interventions``: the total over every run; per success: the
    paper's NI, over the successful runs; ``score``: the mean BARN score, :func:`barn_score`)."""
    n = len(results)
    ok = [r for r in results if r.success]
    scores = [
        barn_score(r.success, r.time_s, ot, lo, hi)
        for r, ot in zip(results, optimal_s, strict=True)
    ]
    return {
        "runs": n,
        "success_rate": round(len(ok) / n, 4) if n else 0.0,
        "success_ci": list(wilson_interval(len(ok), n)),
        "score": round(sum(scores) / n, 4) if n else 0.0,
        "interventions": sum(r.interventions for r in results),
        "interventions_per_success": (
            round(sum(r.interventions for r in ok) / len(ok), 3) if ok else None
        ),
        "timeouts": sum(r.cause == "timeout" for r in results),
        "causes": dict(sorted(Counter(r.cause for r in results).items())),
    }
