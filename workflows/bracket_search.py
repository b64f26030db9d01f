"""A threshold scan by bisection: run only the grid points that bracket the threshold needs.

A grid campaign with ``search = "channel.slope"`` in ``[campaign]`` groups its jobs by the other
swept fields (a slope scan: one group per layer depth) and looks, in each group, for where the
runs' verdict changes from below the threshold (``arrested``) to above it (still flowing:
steady, accelerating, not_steady; the sets of workflows.stop_law), taking the verdict to be
monotone in the searched value. Each round runs, in every group not yet resolved, the middle
of the grid values that lie strictly between the largest value that arrested and the smallest
that flowed and have not run. A run that decides nothing (decelerating, or failed) only takes
its own value out. A group is resolved when no such value is left: its threshold then lies
between two neighbours of the grid (or beyond an end of it, which the stop-law fit reports).

The jobs the search leaves out stay pending: under monotonicity their verdicts follow from
their neighbours'. A grid of n values takes about log2(n + 1) runs per group instead of n
(3 of 7). The groups run in parallel, each going on as soon as its own job has finished.
"""
from __future__ import annotations

from pathlib import Path

from workflows.jobs import job_state
from workflows.stop_law import ARRESTED, FLOWING


def next_index(n: int, verdicts: dict[int, str]) -> int | None:
    """The index (into a group's n values, ascending) to run next, or None when the group is
    resolved. ``verdicts``: index -> run verdict ("failed" for a failed job) of the runs done."""
    below = max((i for i, v in verdicts.items() if v in ARRESTED), default=-1)
    above = min((i for i, v in verdicts.items() if v in FLOWING), default=n)
    if below > above:
        return None     # an arrest above a flow: the scan cannot tell (the stop-law fit says where)
    open_ = [i for i in range(below + 1, above) if i not in verdicts]
    return open_[len(open_) // 2] if open_ else None


def groups(points: list[dict], jobs: list[Path], field: str) -> list[list[tuple[float, Path]]]:
    """The jobs grouped by every swept field but ``field``, each group sorted by its value."""
    by_key: dict[tuple, list[tuple[float, Path]]] = {}
    for point, job in zip(points, jobs):
        key = tuple((k, v) for k, v in point.items() if k != field)
        by_key.setdefault(key, []).append((float(point[field]), job))
    return [sorted(members, key=lambda m: m[0]) for members in by_key.values()]


def search_round(points: list[dict], jobs: list[Path], field: str) -> list[Path]:
    """The jobs of the next round: one per group not yet resolved, from the job folders' states."""
    todo = []
    for members in groups(points, jobs, field):
        verdicts = {}
        for i, (_, job) in enumerate(members):
            state = job_state(job)
            if state["status"] == "done":
                verdicts[i] = state.get("verdict") or "done"
            elif state["status"] == "failed":
                verdicts[i] = "failed"
        i = next_index(len(members), verdicts)
        if i is not None:
            todo.append(members[i][1])
    return todo
