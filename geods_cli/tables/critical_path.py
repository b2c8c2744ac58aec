"""How long a table sweep takes on N workers, from the seconds of its jobs.

A sweep is a set of independent jobs (:mod:`geods_cli.tables.sweep`), each run by one worker at a
time. On N workers no schedule finishes before max(longest job, total / N): the longest job is the
sweep's critical path, and N workers do at most N job-seconds per second. The longest-first greedy
schedule (each job, longest first, to the worker that frees first: Graham's LPT rule, within
4/3 − 1/(3N) of the best schedule) is what a launcher handing jobs to free workers achieves at
best; :func:`estimates` gives both, for a list of worker counts. Job seconds measured on one
machine predict another machine's sweep only as far as its cores are as fast.
"""

from __future__ import annotations

import heapq
from typing import Mapping, Sequence

__all__ = ["WORKERS", "estimates", "lower_bound", "lpt_makespan", "markdown"]

#: The worker counts of the estimate table.
WORKERS = (1, 2, 4, 8, 16, 32, 64)


def lower_bound(seconds: Sequence[float], workers: int) -> float:
    """max(longest job, total / workers): no schedule on ``workers`` workers finishes sooner."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    return max(max(seconds, default=0.0), sum(seconds) / workers)


def lpt_makespan(seconds: Sequence[float], workers: int) -> float:
    """The wall time of the longest-first greedy schedule on ``workers`` workers."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    free = [0.0] * min(workers, max(len(seconds), 1))
    for s in sorted(seconds, reverse=True):
        heapq.heappush(free, heapq.heappop(free) + float(s))
    return max(free)


def estimates(jobs: Mapping[str, float], workers: Sequence[int] = WORKERS) -> dict:
    """The sweep's job count, total and longest job (its name) and, per worker count, the lower
    bound and the LPT makespan (seconds)."""
    if not jobs:
        return {"jobs": 0, "total": 0.0, "longest": 0.0, "longest_job": None, "workers": []}
    seconds = [float(s) for s in jobs.values()]
    name = max(jobs, key=lambda k: jobs[k])
    return {
        "jobs": len(seconds), "total": sum(seconds), "longest": float(jobs[name]), "longest_job": name,
        "workers": [{"n": int(n), "bound": lower_bound(seconds, n), "lpt": lpt_makespan(seconds, n)} for n in workers],
    }


def _hm(seconds: float) -> str:
    minutes = seconds / 60.0
    return f"{minutes:.1f} min" if minutes < 90 else f"{minutes / 60:.1f} h"


def markdown(est: dict, title: str = "Sweep time on N workers") -> str:
    """The estimate as a Markdown section: totals, then one row per worker count."""
    lines = [f"## {title}", ""]
    if not est["jobs"]:
        return "\n".join(lines + ["No job recorded its seconds.", ""])
    lines += [f"{est['jobs']} jobs, {_hm(est['total'])} of job time in all; the longest, `{est['longest_job']}`, "
              f"took {_hm(est['longest'])} (the critical path: no number of workers finishes sooner).", "",
              "| workers | at least | longest-first schedule |", "|---:|---:|---:|"]
    lines += [f"| {w['n']} | {_hm(w['bound'])} | {_hm(w['lpt'])} |" for w in est["workers"]]
    return "\n".join(lines + [""])
