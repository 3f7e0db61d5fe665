"""The paper's closed-loop metrics, from :class:`~vamos_sim.nav.runner.RunResult` lists.

Per selection mode: success rate, interventions on successful runs (their total), time-outs
(a count), path choices (runs per first region entered, e.g. stairs / ramp), and for finding
the failing link: failure causes and, over all planning steps, how often the chosen candidate
followed each route.
"""

from __future__ import annotations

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
